"""The evaluation harness and leaderboard: ``python -m evaluation --profile quick``."""

from .harness import Profile, build_leaderboard, load_profile, run_profile

__all__ = ["Profile", "build_leaderboard", "load_profile", "run_profile"]
