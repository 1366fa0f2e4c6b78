"""Baseline tuners (GA, CMA-ES, PPO, random search, model-based): see the open baselines issue."""
