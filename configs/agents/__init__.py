"""Shipped agent training configs, installed as ev_gym.resources.configs.agents (see ev_gym/resources)."""
