"""The evaluation harness: agents x seeds x budget on the training task, scored on a held-out suite.

Protocol (``docs/harness.md``): every (agent, seed) tunes with the same budget of episodes on the
training task (StewartPD-v1's nominal step). Its best gains (or, for an entry that returns a policy, its
policy) are then scored once on every mission of :data:`evaluation.suite.SUITE`. Fixed entries
(the paper's gains, the model-based tuner, mid-range gains) are scored the same way. Each finished
(agent, seed) is stored atomically under ``OUT/runs/<profile>/<agent>/seed-<s>/``, so an
interrupted leaderboard resumes where it stopped, and the same profile gives the same numbers.

The harness is in parts, each owning one concept (docs/layout.md): :mod:`evaluation.profile` (the
profile schema), :mod:`evaluation.scoring` (scoring a run, one job, staleness),
:mod:`evaluation.jobs` (the pool, Ray and the resumable board run), :mod:`evaluation.board`
(aggregation into the board), :mod:`evaluation.stats` (the statistics) and
:mod:`evaluation.report` (Markdown, CSV, figures). This module is their front door.
"""

from __future__ import annotations

from .board import Board, BoardEntry, build_leaderboard, heldout_estimates, random_median_cost, static_sag
from .jobs import JobFailed, board_profile_name, run_profile
from .profile import PROFILE_DIR, Profile, load_profile, shipped_profiles
from .report import CSV_FIELDS, leaderboard_csv, leaderboard_markdown, write_outputs
from .scoring import anytime_scores, read_run_json, run_job, score_entry, stale_reason

__all__ = [
    "Profile", "load_profile", "shipped_profiles", "run_profile", "score_entry", "anytime_scores", "build_leaderboard", "PROFILE_DIR",
    "JobFailed", "stale_reason", "run_job", "read_run_json", "board_profile_name", "heldout_estimates", "static_sag",
    "random_median_cost", "Board", "BoardEntry", "leaderboard_markdown", "leaderboard_csv", "write_outputs", "CSV_FIELDS",
]  # fmt: skip


def __getattr__(name: str):  # LEARNERS and FIXED: read from the tuner registry
    from . import profile

    return getattr(profile, name)
