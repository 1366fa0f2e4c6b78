"""Run checkpoints: the run's own state as data, third-party state pickled behind a digest.

A checkpoint is one file, written atomically after every iteration, in two parts:

1. a header line of JSON (nothing in it is executed when read): the format, the run's identity
   (agent, seed, environment arguments, task set, options), every field of the
   :class:`~agents.base.RunState` that is plain data (episodes, best cost and action, history,
   anytime snapshots, times), written losslessly (arrays with their dtype, floats with ``repr``,
   non-finite floats and non-string keys tagged), and a SHA-256 digest of the rest of the header
   and the second part together;
2. the pickled state of the algorithm itself (``RunState.algo``, a batch in flight, and any field
   that is not plain data): a pycma strategy, an Optuna study, an SB3 run record, a plugin's
   ask/tell object. These libraries offer no data-only format that resumes exactly.

:func:`read_header` parses only the first part; the run checks its identity against the header
before anything is unpickled, and :func:`load_state` unpickles the second part only when its
digest is the one written at save time. Both refuse a file whose digest does not match: an edited
header (a best cost changed by one digit) is refused like an edited pickle. The digest catches a
damaged or edited file and a file put together from two runs; it does not make an untrusted file
safe: **a run directory is
trusted** like a Python file is (unpickling runs code), so resume only runs that you or your
own jobs wrote.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pickle
from typing import Any

import numpy as np

from stewart_env.io import atomic_write

__all__ = ["FORMAT", "MAGIC", "CheckpointError", "encode", "decode", "save", "read_header", "load_state"]

#: 3: the digest covers the header too (format 2's covered the pickled part only)
FORMAT = 3
MAGIC = b"stewart-gym checkpoint\n"
#: RunState fields always kept in the pickled part (the algorithm's own objects)
PICKLED_FIELDS = ("algo", "pending")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message names the file and what to do."""


# ---------------------------------------------------------------------------- the data codec


def encode(o: Any) -> Any:
    """``o`` as JSON-able data that :func:`decode` turns back into an equal object, bit for bit:
    None, bools, ints, strings, floats (non-finite ones tagged), numpy scalars and arrays (tagged
    with dtype and shape), lists, tuples (tagged) and dicts (tagged when a key is not a string).
    Anything else raises TypeError."""
    if o is None or isinstance(o, (bool, str)):
        return o
    if isinstance(o, (int, np.integer)) and not isinstance(o, (bool, np.bool_)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, (float, np.floating)):
        f = float(o)
        return f if math.isfinite(f) else {"__float__": repr(f)}
    if isinstance(o, np.ndarray):
        if o.dtype.kind not in "biuf":
            raise TypeError(f"cannot store an array of dtype {o.dtype} as data")
        return {"__ndarray__": encode(o.ravel().tolist()), "dtype": o.dtype.str, "shape": list(o.shape)}
    if isinstance(o, list):
        return [encode(x) for x in o]
    if isinstance(o, tuple):
        return {"__tuple__": [encode(x) for x in o]}
    if isinstance(o, dict):
        if all(isinstance(k, str) and not k.startswith("__") for k in o):
            return {k: encode(v) for k, v in o.items()}
        return {"__dict__": [[encode(k), encode(v)] for k, v in o.items()]}
    raise TypeError(f"cannot store {type(o).__name__} as data")


def decode(o: Any) -> Any:
    """The inverse of :func:`encode`."""
    if isinstance(o, list):
        return [decode(x) for x in o]
    if not isinstance(o, dict):
        return o
    if "__float__" in o:
        return float(o["__float__"])
    if "__ndarray__" in o:
        return np.array(decode(o["__ndarray__"]), dtype=np.dtype(o["dtype"])).reshape(o["shape"])
    if "__tuple__" in o:
        return tuple(decode(x) for x in o["__tuple__"])
    if "__dict__" in o:
        return {_hashable(decode(k)): decode(v) for k, v in o["__dict__"]}
    return {k: decode(v) for k, v in o.items()}


def _hashable(k: Any) -> Any:
    return tuple(_hashable(x) for x in k) if isinstance(k, (list, tuple)) else k


# ---------------------------------------------------------------------------- the file


def save(path: str, identity: dict, state: Any) -> None:
    """Write the checkpoint of ``state`` (a RunState) with ``identity`` (a dict of plain data)
    to ``path``, atomically. A state that cannot be pickled raises TypeError naming the field."""
    data, pickled = {}, {}
    for f in dataclasses.fields(state):
        v = getattr(state, f.name)
        if f.name in PICKLED_FIELDS:
            pickled[f.name] = v
            continue
        try:
            data[f.name] = encode(v)
        except TypeError:
            pickled[f.name] = v
    blob = pickle.dumps(pickled, protocol=pickle.HIGHEST_PROTOCOL)
    header = {"format": FORMAT, "identity": encode(identity), "state": data, "pickled": sorted(pickled)}
    header["sha256"] = _digest(header, blob)
    line = json.dumps(header, allow_nan=False, separators=(",", ":")).encode()
    atomic_write(path, MAGIC + line + b"\n" + blob)


def _digest(header: dict, blob: bytes) -> str:
    """SHA-256 of the header (less its digest, in its written form) and the pickled part."""
    rest = {k: v for k, v in header.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(rest, allow_nan=False, separators=(",", ":")).encode() + b"\n" + blob).hexdigest()


def _split(path: str) -> tuple[dict, bytes]:
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise CheckpointError(f"checkpoint {path} is unreadable ({e.strerror}); start the run again with overwrite") from None
    if not raw.startswith(MAGIC):
        raise CheckpointError(
            f"checkpoint {path} is unreadable: not a stewart-gym checkpoint of format {FORMAT} (an older version's, or another file); "
            "nothing in it was loaded; delete it or start the run again with overwrite"
        )
    end = raw.find(b"\n", len(MAGIC))
    try:
        header = json.loads(raw[len(MAGIC) : end].decode()) if end > 0 else None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"checkpoint {path} is unreadable: its header is not valid JSON ({e}); delete it or start the run again with overwrite") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT or not isinstance(header.get("sha256"), str):
        raise CheckpointError(f"checkpoint {path} is unreadable: its header is not a format-{FORMAT} checkpoint header; delete it or start the run again with overwrite")
    blob = raw[end + 1 :]
    try:
        ok = _digest(header, blob) == header["sha256"]
    except ValueError:  # a non-finite float put into the header
        ok = False
    if not ok:
        raise CheckpointError(
            f"checkpoint {path} is unreadable: its digest differs from the one recorded at save time (the header or the pickled "
            "state was changed or damaged); nothing in it was unpickled; delete it or start the run again with overwrite"
        )
    return header, blob


def read_header(path: str) -> dict:
    """The checkpoint's header: ``{"identity": {...}, "state": {...}, ...}`` decoded, with
    nothing unpickled."""
    header, _ = _split(path)
    return {**header, "identity": decode(header.get("identity", {}))}


def load_state(path: str, state_cls: type) -> Any:
    """The RunState saved at ``path``: the pickled part is loaded only after its SHA-256 digest
    matches the header's (the one written at save time)."""
    header, blob = _split(path)  # the digest of the header and the pickled part checked
    try:
        pickled = pickle.loads(blob)
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, IndexError, TypeError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path} is unreadable ({type(e).__name__}: {e}); delete it or start the run again with overwrite") from None
    names = {f.name for f in dataclasses.fields(state_cls)}
    fields = {k: decode(v) for k, v in header["state"].items() if k in names}
    fields.update({k: v for k, v in pickled.items() if k in names})
    return state_cls(**fields)
