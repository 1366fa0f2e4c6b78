"""Evaluation harness and leaderboard: see the open harness issue."""
