"""Shipped drive cycles (CSV) and their provenance, installed as ev_gym.resources.cycles (see ev_gym/resources)."""
