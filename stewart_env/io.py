"""Atomic, strictly valid output files, shared by the agents and the evaluation harness."""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
from typing import Any

import numpy as np

__all__ = ["atomic_write", "atomic_json", "atomic_savefig", "json_safe", "dir_lock", "LockedError", "seed_arg", "markdown_text", "plot_text"]

#: what a name needs in Markdown to stay text: HTML's specials as entities (python-markdown and
#: CommonMark pass raw HTML through, and python-markdown has no backslash escape for "<"), the
#: table separator as an entity, emphasis, code and link marks backslash-escaped
_MD = {"&": "&amp;", "<": "&lt;", ">": "&gt;", "|": "&#124;", "\\": "\\\\", "`": "\\`", "*": "\\*", "_": "\\_", "[": "\\[", "]": "\\]", "#": "\\#"}


def markdown_text(s: Any) -> str:
    """``s`` as literal Markdown text on one line (a report's name, description or path): no raw
    HTML, no table cell break, no emphasis or link; control characters as spaces."""
    return "".join(_MD.get(c, c if c.isprintable() else " ") for c in str(s))


def plot_text(s: Any) -> str:
    """``s`` as literal matplotlib text: a ``$`` escaped (it starts mathtext, whose parser fails
    on text that is not math), control characters as spaces."""
    return "".join("\\$" if c == "$" else c if c.isprintable() else " " for c in str(s))


def atomic_write(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp.{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def json_safe(o: Any) -> Any:
    """``o`` with numpy values as Python ones and every non-finite float as ``None`` (JSON has
    no NaN or Infinity)."""
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def atomic_json(path: str, obj: Any) -> None:
    """Write ``obj`` as strict JSON (``allow_nan=False`` after :func:`json_safe`), atomically."""
    atomic_write(path, (json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n").encode())


class LockedError(RuntimeError):
    """Another process holds the lock of an output directory."""


@contextlib.contextmanager
def dir_lock(directory: str, what: str = "run"):
    """Hold an exclusive lock on ``directory`` (a ``.lock`` file in it) for the duration, so that
    two processes never write into one output directory; a second one fails at once, naming the
    holder's pid."""
    os.makedirs(directory, exist_ok=True)
    path = os.path.join(directory, ".lock")
    f = open(path, "a+")
    try:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "?"
            raise LockedError(f"{directory} is in use by another {what} (pid {holder}); wait for it or choose another output directory") from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        yield
    finally:
        f.close()  # closing releases the lock


def atomic_savefig(fig, path: str, **kwargs: Any) -> None:
    """``fig.savefig(path)`` through a temporary file and an atomic rename."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    root, ext = os.path.splitext(path)
    tmp = f"{root}.tmp.{os.getpid()}{ext}"
    fig.savefig(tmp, **kwargs)
    os.replace(tmp, path)


#: the largest seed a run takes (numpy's SeedSequence takes any non-negative integer; pycma and
#: the episode seeds are derived from it within 32 bits)
MAX_SEED = 2**32 - 1


def seed_arg(text: str) -> int:
    """``argparse`` type of a ``--seed``: an integer in [0, 2**32 - 1], or an error naming the value."""
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed must be an integer in [0, {MAX_SEED}], got {text!r}") from None
    if not 0 <= v <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed must be an integer in [0, {MAX_SEED}], got {v}")
    return v
