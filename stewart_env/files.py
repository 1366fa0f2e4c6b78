"""The machine-file format's primitives, shared by the model's and the machine's readers and
writers: the format version, the error type, and TOML read and write (floats written with
``repr``, so they read back to the same doubles). Nothing here knows a model or a machine."""

from __future__ import annotations

import math
import os
try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib
from typing import Any, Mapping

import numpy as np

__all__ = ["FORMAT", "MachineFileError", "read_toml", "loads_toml", "dumps_toml", "check_format"]

#: The machine-file format version this package reads and writes.
FORMAT = 1


class MachineFileError(ValueError):
    """A machine file or dict that cannot be read; the message names the file, key and value."""


def loads_toml(text: bytes, path: str, kind: str = "machine file") -> dict:
    """The tables of a TOML file's text (``kind`` and ``path`` name it in errors: a machine file,
    a requirements file)."""
    if text.startswith(b"\xef\xbb\xbf"):
        raise MachineFileError(f"{kind} {path}: starts with a UTF-8 byte-order mark (BOM), which TOML does not allow; save it as UTF-8 without BOM")
    try:
        return tomllib.loads(text.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise MachineFileError(f"{kind} {path}: not valid TOML: {e}") from None


def read_toml(path: str | os.PathLike) -> dict:
    """The tables of the machine file at ``path``; an unreadable file or bad TOML is a
    :class:`MachineFileError` that names it."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            text = f.read()
    except OSError as e:
        raise MachineFileError(f"machine file {path}: cannot read it ({e.strerror})") from None
    return loads_toml(text, path)


def check_format(d: Mapping[str, Any], where: str) -> None:
    """Refuse a file of another format version than :data:`FORMAT`."""
    fmt = d.get("format")
    if fmt != FORMAT:
        raise MachineFileError(f"{where}: format must be {FORMAT}, got {fmt!r}" + (" (missing)" if fmt is None else ""))


#: TOML's short escapes; every other control character (U+0000 to U+001F, U+007F) is \uXXXX
_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def toml_string(v: Any) -> str:
    """``v`` as a TOML basic string: backslash, quote and every control character escaped (TOML
    1.0 allows none of U+0000 to U+001F or U+007F unescaped), other characters as they are, so
    any name reads back the same with ``tomllib``."""
    out = []
    for c in str(v):
        e = _TOML_ESCAPES.get(c)
        out.append(e if e is not None else f"\\u{ord(c):04X}" if ord(c) < 0x20 or ord(c) == 0x7F else c)
    return '"' + "".join(out) + '"'


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not math.isfinite(f):
            raise ValueError(f"TOML machine files hold finite numbers only, got {f!r}")
        return repr(f)  # shortest repr: reads back to the same double
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        items = [_toml_value(x) for x in v]
        if items and isinstance(v[0], (list, tuple, np.ndarray)):
            return "[\n    " + ",\n    ".join(items) + ",\n]"
        return "[" + ", ".join(items) + "]"
    raise ValueError(f"cannot write {v!r} to TOML")


def dumps_toml(d: Mapping[str, Any]) -> str:
    """TOML text of a machine file's dict: top-level scalars, then one table per dict value.
    Floats are written with ``repr``, so reading them back gives the same numbers."""
    lines = []
    for k, v in d.items():
        if not isinstance(v, Mapping):
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, Mapping):
            lines.append("")
            lines.append(f"[{k}]")
            for kk, vv in v.items():
                lines.append(f"{kk} = {_toml_value(vv)}")
    return "\n".join(lines) + "\n"
