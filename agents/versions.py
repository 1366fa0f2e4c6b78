"""The versions of the libraries a run's numbers depend on, recorded in every ``result.json`` and
in the board, so that a board built from runs of other versions can say so."""

from __future__ import annotations

import importlib.metadata as md
import platform

__all__ = ["RESULT_LIBRARIES", "library_versions", "version_differences"]

#: the distributions whose versions can change a run's numbers: the simulator's (numpy, numba,
#: scipy, gymnasium), the tuners' (pycma, Optuna with its CMA-ES sampler's ``cmaes``, Nevergrad)
#: and the learners' (stable-baselines3, torch), and this package itself
RESULT_LIBRARIES = ("stewart-gym", "numpy", "scipy", "numba", "gymnasium", "cma", "optuna", "cmaes", "nevergrad", "stable-baselines3", "torch")


def library_versions() -> dict[str, str | None]:
    """``{distribution: version or None (not installed)}`` for :data:`RESULT_LIBRARIES`, and Python's."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in RESULT_LIBRARIES:
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def version_differences(now: dict, runs: dict[str, dict | None]) -> dict:
    """How the versions recorded by ``runs`` (``{run name: its result's versions, or None for a
    run that recorded none}``) differ from ``now``: ``{"not_recorded": [run names], "differ":
    {library: {"now": version, "runs": {version: [run names]}}}}``; both empty when every run
    recorded exactly ``now``'s versions of :data:`RESULT_LIBRARIES` and Python."""
    not_recorded = sorted(name for name, v in runs.items() if not isinstance(v, dict))
    differ: dict = {}
    for lib in ("python", *RESULT_LIBRARIES):
        seen: dict = {}
        for name, v in runs.items():
            if isinstance(v, dict) and lib in v and v[lib] != now.get(lib):
                seen.setdefault(str(v[lib]), []).append(name)
        if seen:
            differ[lib] = {"now": now.get(lib), "runs": {k: sorted(names) for k, names in sorted(seen.items())}}
    return {"not_recorded": not_recorded, "differ": differ}
