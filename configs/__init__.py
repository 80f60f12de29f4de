"""Shipped model configs and the benchmark protocol, installed as ev_gym.resources.configs (see ev_gym/resources)."""
