"""Where numba caches the compiled kernels: a directory keyed by a hash of every kernel source.

numba's own on-disk cache (``cache=True``) is keyed by each function's file, so a compiled
function in ``_batch.py`` that calls into ``dynamics.py`` kept the old code after an edit to
``dynamics.py`` and silently returned the old physics. Here every kernel module is compiled into
``<cache root>/<numba version>-<hash of all kernel files>/`` (the files found by
:func:`kernel_files`: every module of the package that uses numba): an edit to any of them is a new
directory, so nothing stale is ever loaded. Inside it a kernel is filed by its path within the
package and stamped by its file's content (:class:`PackageCacheLocator`), not by the checkout's
absolute path as numba files it, so a checkout and a wheel installed from it share one cache. The root is ``$STEWART_GYM_CACHE_DIR``, else
``$NUMBA_CACHE_DIR/stewart-gym``, else ``$XDG_CACHE_HOME/stewart-gym`` (``~/.cache``). Only the
package's own kernels use it: numba's setting is restored once they are imported.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
from pathlib import Path

from numba.core import caching as numba_caching
from numba.core import config as numba_config

# numba renamed these (0.59: _UserProvidedCacheLocator, _CacheImpl)
UserProvidedCacheLocator = getattr(numba_caching, "UserProvidedCacheLocator", None) or numba_caching._UserProvidedCacheLocator
_CacheImpl = getattr(numba_caching, "CacheImpl", None) or numba_caching._CacheImpl

_NUMBA_USE = re.compile(rb"^\s*(?:from\s+numba\b|import\s+numba\b)|@(?:numba\.)?(?:njit|jit|vectorize|guvectorize|cfunc)\b", re.M)


def kernel_files(root: "str | os.PathLike | None" = None) -> tuple[str, ...]:
    """Every module of the package (``root``, default this one) that uses numba, found by reading
    the source (an import of numba or a numba decorator), as paths relative to ``root``. A
    compiled function can only call compiled functions, so these are all the sources a kernel can
    depend on; the list is never kept by hand (a hand-kept one once left out ``gains.py``, whose
    compiled gain map the simulator's kernels call, and a warm cache kept its old code)."""
    here = Path(root) if root is not None else Path(__file__).parent
    out = [p.relative_to(here).as_posix() for p in sorted(here.rglob("*.py")) if _NUMBA_USE.search(p.read_bytes())]
    return tuple(out)


def source_hash(root: "str | os.PathLike | None" = None) -> str:
    """A hash of the source of every module of :func:`kernel_files` (names and contents)."""
    h = hashlib.sha256()
    here = Path(root) if root is not None else Path(__file__).parent
    for name in kernel_files(here):
        h.update(name.encode() + b"\0")
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


def block_width() -> int:
    """The rollouts a block of the batch kernel (:mod:`stewart_env._block`) advances at once: the
    doubles of the CPU's widest vector registers (8 with AVX-512, 4 with AVX2, 2 otherwise) times
    two, so that each formula fills two vectors, or ``$STEWART_GYM_BLOCK_WIDTH``. It is a
    compile-time constant of those kernels, and part of :func:`cache_dir`."""
    env = os.environ.get("STEWART_GYM_BLOCK_WIDTH")
    if env:
        try:
            w = int(env)
        except ValueError:
            w = 0
        if not 1 <= w <= 256:
            raise ValueError(f"STEWART_GYM_BLOCK_WIDTH must be an integer in [1, 256], got {env!r}")
        return w
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features()
    lanes = 8 if features.get("avx512f") else 4 if features.get("avx2") or features.get("avx") else 2
    return 2 * lanes


def _package_dir() -> Path:
    return Path(__file__).resolve().parent


class PackageCacheLocator(UserProvidedCacheLocator):
    """numba's locator for this package's kernels: filed under :func:`cache_dir` by the module's
    path inside the package (``stewart_env/envs``), stamped by a hash of the file's content. numba's
    own locator files a kernel under a hash of the directory's absolute path, so the same source
    compiled again in every checkout and in every environment it was installed into (CI compiled
    every kernel twice). The content stamp makes the index valid only for the source it was built
    from, whatever the file's path or time stamp; :func:`cache_dir` already changes with any kernel
    file's content, so a kernel never loads code compiled from other sources."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        rel = Path(py_file).resolve().parent.relative_to(_package_dir())
        self._cache_path = os.path.join(numba_config.CACHE_DIR, *("stewart_env",) + rel.parts)
        self._stamp = hashlib.sha256(Path(py_file).read_bytes()).hexdigest()

    def get_source_stamp(self):
        return self._stamp

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().parent.relative_to(_package_dir())
        except (ValueError, OSError):
            return None  # not one of this package's modules: numba's own locators
        return super().from_function(py_func, py_file)


def cache_dir() -> str:
    import numba

    root = os.environ.get("STEWART_GYM_CACHE_DIR")
    if not root:
        if os.environ.get("NUMBA_CACHE_DIR"):
            root = os.path.join(os.environ["NUMBA_CACHE_DIR"], "stewart-gym")
        else:
            root = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "stewart-gym")
    return os.path.join(root, f"numba-{numba.__version__}-{source_hash()}-w{block_width()}")


@contextlib.contextmanager
def kernel_cache():
    """Compile (and cache) the kernels decorated inside this block under :func:`cache_dir`."""
    old, old_locators = numba_config.CACHE_DIR, _CacheImpl._locator_classes
    numba_config.CACHE_DIR = cache_dir()
    _CacheImpl._locator_classes = [PackageCacheLocator, *old_locators]
    try:
        yield
    finally:
        numba_config.CACHE_DIR, _CacheImpl._locator_classes = old, old_locators


def prefer_forksafe_threads() -> None:
    """Use numba's ``forksafe`` threading layer unless the user chose one (NUMBA_THREADING_LAYER
    or numba.config). GNU OpenMP, numba's default where present, cannot be used again in a process
    forked after a parallel kernel ran, so AsyncVectorEnv or SB3's SubprocVecEnv with the default
    fork start died once the parent had simulated; ``forksafe`` takes TBB if it is installed
    (fork- and thread-safe, a few microseconds more a parallel call than OpenMP) and numba's
    workqueue otherwise (fork-safe, but far slower to start a parallel call; not for parallel kernels
    called from several Python threads at once: ``pip install tbb`` for that;
    ``benchmarks/threading_layers.py``). It has no effect once a parallel kernel has run in this
    process."""
    from numba.core import config

    if not os.environ.get("NUMBA_THREADING_LAYER") and config.THREADING_LAYER == "default":
        config.THREADING_LAYER = "forksafe"
