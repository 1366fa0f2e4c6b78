"""What a benchmark ran on, for its JSON: the CPU (model, LLVM's name for it, its widest vector
instructions), how many CPUs the process may use and how many the host has, the platform, Python.

Speed figures only compare within one machine, so each JSON says which machine that was: the
host's CPU count alone does not (a run pinned with ``taskset`` to 2 of 16 CPUs reports 16), nor
does the platform string.
"""

from __future__ import annotations

import os
import platform
from typing import Any


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def machine(**extra: Any) -> dict[str, Any]:
    """The machine record of a benchmark's JSON, with ``extra`` entries (library versions, the
    thread count, the block width) after the common ones."""
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features()
    isa = next((k for k in ("avx512f", "avx2", "avx", "sse4.2", "neon") if features.get(k)), None)
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "cpu_count": os.cpu_count(), "usable_cpus": usable, "cpu_model": _cpu_model(), "llvm_cpu": llvm.get_host_cpu_name(),
        "widest_vectors": isa, "platform": platform.platform(), "python": platform.python_version(), **extra,
    }  # fmt: skip
