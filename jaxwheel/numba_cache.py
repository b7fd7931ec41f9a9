"""Numba's on-disk cache for jaxwheel's kernels, keyed on the whole package's source.

Numba's own cache lives next to each source file (``__pycache__``) and is checked against that
file alone. Two consequences:
- a kernel that inlines a function from another module (``jaxwheel.angles.wrap_njit``, the
  planner's heap) keeps its stale machine code when only that other module changes (numba
  documents this: changes in dependencies are not detected);
- every fresh clone or checkout compiles every kernel again (~30 s of CPU for the planner and
  simulator kernels), although the code is the same.

This locator keeps jaxwheel's kernels under ``~/.cache/jaxwheel/numba/<tree hash>/<module
dir>``, where the tree hash covers every ``.py`` file of the package: any change anywhere in
the package is a fresh cache, and identical trees (clones of one commit) share theirs. It goes
first in numba's list of cache locators (``CacheImpl._locator_classes``, not a public API: written
against numba 0.68, and tests/test_numba_cache.py checks it is consulted); functions outside the package, an unwritable cache directory, ``NUMBA_CACHE_DIR`` set by the
user or ``JAXWHEEL_NUMBA_CACHE=off`` fall back to numba's own locators.

Importing this module installs the locator. Every module that decorates a cached kernel imports
it (``from jaxwheel import numba_cache``), and only those: ``import jaxwheel`` stays free of
numba, so the bridge's guardian process is ready in ~0.1 s.
"""

import functools
import hashlib
import os
import shutil
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
KEEP_TREES = 8  # cache directories of this many most recently used source trees are kept


def cache_root() -> Path | None:
    """The directory of every tree's kernels (JAXWHEEL_NUMBA_CACHE), None when off."""
    setting = os.environ.get("JAXWHEEL_NUMBA_CACHE", "")
    if setting == "off" or os.environ.get("NUMBA_CACHE_DIR"):
        return None
    return Path(setting or os.path.expanduser("~/.cache/jaxwheel/numba"))


@functools.cache
def tree_hash(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 over the package's .py files (relative path and contents), in sorted order."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.cache
def tree_dir(root: Path) -> Path | None:
    """This tree's cache directory, created and marked as used; the oldest others pruned.
    None when it cannot be written (numba's own locators take over)."""
    here = root / tree_hash()[:20]
    try:
        here.mkdir(parents=True, exist_ok=True)
        os.utime(here)
        others = sorted((p for p in root.iterdir() if p.is_dir() and p != here),
                        key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return None
    for old in others[KEEP_TREES - 1:]:
        shutil.rmtree(old, ignore_errors=True)
    return here


def make_locator():
    """The locator class (numba imported only here, when a kernel is decorated)."""
    from numba.core.caching import _CacheLocator

    class PackageTreeLocator(_CacheLocator):
        def __init__(self, py_func, path: Path, directory: Path):
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = directory / path.parent.relative_to(PACKAGE_DIR)

        def get_cache_path(self) -> str:
            return str(self._cache_path)

        def get_source_stamp(self) -> str:
            return tree_hash()

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            path = Path(py_file).resolve()
            root = cache_root()
            if root is None or not path.is_relative_to(PACKAGE_DIR) or path.suffix != ".py":
                return None
            directory = tree_dir(root)
            if directory is None:
                return None
            locator = cls(py_func, path, directory)
            try:
                locator.ensure_cache_path()
            except OSError:
                return None
            return locator

    return PackageTreeLocator


def install() -> None:
    """Put the package-tree locator first in numba's list (idempotent)."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # renamed in numba 0.61
    if not any(c.__name__ == "PackageTreeLocator" for c in impl._locator_classes):
        impl._locator_classes.insert(0, make_locator())


install()
