"""One-off studies on the measured trips (each a `python -m` entry point that prints a table)."""
