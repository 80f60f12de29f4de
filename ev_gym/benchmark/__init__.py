"""Baseline-vs-learned benchmark: one evaluation loop (episodes.py), the policy names and providers
(policy_catalog.py), reference heuristics and an open-loop bound (references.py, heuristic_tuning.py), the grid
runner (run.py), tables (table.py) and figures (figures.py)."""

from ev_gym.benchmark.run import BenchmarkResult, run_benchmark

__all__ = ["BenchmarkResult", "run_benchmark"]
