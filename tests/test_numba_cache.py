"""jaxwheel.numba_cache: every cached kernel of the package is located by the source tree's hash,
a kernel compiled by one process is loaded by the next (from another checkout of the same
tree), any source change is a fresh cache, and the fallbacks leave numba's own locators."""

import importlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numba
import pytest

from jaxwheel import numba_cache
from jaxwheel.numba_cache import PACKAGE_DIR, tree_dir, tree_hash

KERNEL_FILES = sorted(p for p in PACKAGE_DIR.rglob("*.py")
                      if "numba.njit(" in (text := p.read_text()) and "cache=True" in text)
KERNEL_MODULES = [".".join(p.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
                  for p in KERNEL_FILES]
INSTALL = "from jaxwheel import numba_cache  # noqa: F401"


def cached_dispatchers(module):
    return [v for v in vars(module).values()
            if isinstance(v, numba.core.registry.CPUDispatcher) and v._cache is not None
            and v.py_func.__module__ == module.__name__]


def test_every_module_with_a_cached_kernel_installs_the_locator():
    assert len(KERNEL_FILES) >= 14
    for path in KERNEL_FILES:
        assert INSTALL in path.read_text(), f"{path}: import jaxwheel.numba_cache before numba"


def test_importing_jaxwheel_or_the_guardian_imports_no_numba():
    """The guardian (python -m jaxwheel.bridge.guardian) must be ready in ~0.1 s."""
    probe = "import sys, jaxwheel, jaxwheel.bridge.guardian; print('numba' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=60)
    assert proc.stdout.strip() == "False", proc.stderr[-2000:]


@pytest.mark.parametrize("name", KERNEL_MODULES)
def test_every_cached_kernel_is_located_by_the_tree_hash(name):
    kernels = cached_dispatchers(importlib.import_module(name))
    assert kernels, f"{name} has no cached kernel at module level"
    for kernel in kernels:
        locator = kernel._cache._impl.locator
        assert type(locator).__name__ == "PackageTreeLocator", kernel
        path = Path(locator.get_cache_path())
        assert path.parent.name == tree_hash()[:20] or tree_hash()[:20] in path.parts
        assert locator.get_source_stamp() == tree_hash()


def test_tree_hash_covers_every_file_its_name_and_contents(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    first = tree_hash.__wrapped__(pkg)
    assert tree_hash.__wrapped__(pkg) == first  # deterministic
    (pkg / "sub" / "b.py").write_text("y = 3\n")  # a dependency of a kernel, say
    changed = tree_hash.__wrapped__(pkg)
    (pkg / "sub" / "b.py").rename(pkg / "sub" / "c.py")
    renamed = tree_hash.__wrapped__(pkg)
    assert len({first, changed, renamed}) == 3


def test_old_trees_are_pruned_and_this_one_kept(tmp_path):
    for i in range(numba_cache.KEEP_TREES + 3):
        old = tmp_path / f"old{i:02d}"
        old.mkdir()
        os.utime(old, (1000 + i, 1000 + i))
    here = tree_dir.__wrapped__(tmp_path)
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert here.is_dir() and here.name in kept and len(kept) == numba_cache.KEEP_TREES
    assert f"old{numba_cache.KEEP_TREES + 2:02d}" in kept and "old00" not in kept  # newest kept


def test_fallbacks_leave_numbas_own_locators(monkeypatch, tmp_path):
    locator = numba_cache.make_locator()
    kernel = cached_dispatchers(importlib.import_module("jaxwheel.sim.collision"))[0].py_func
    source = kernel.__code__.co_filename
    monkeypatch.setenv("JAXWHEEL_NUMBA_CACHE", "off")
    assert locator.from_function(kernel, source) is None
    monkeypatch.setenv("JAXWHEEL_NUMBA_CACHE", str(tmp_path))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # the user's own choice wins
    assert locator.from_function(kernel, source) is None
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    assert locator.from_function(kernel, str(tmp_path / "elsewhere.py")) is None
    assert locator.from_function(kernel, source) is not None


PROBE = """
import json, numpy as np
from jaxwheel.sim import collision
k = collision._clearance_kernel
occ = np.zeros((40, 40), np.bool_)
k(occ, 2, 1.0, 1.0, 0.0, 0.1, 0.3, 0.2, 0.05, 10, 0.6)
print(json.dumps({"hits": sum(k.stats.cache_hits.values()),
                  "misses": sum(k.stats.cache_misses.values())}))
"""


def test_a_kernel_compiled_once_is_loaded_from_another_checkout(tmp_path):
    """Two copies of the package (two clones of one commit) share the compiled kernel."""
    env = {**os.environ, "JAXWHEEL_NUMBA_CACHE": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    runs = []
    for clone in ("a", "b"):
        root = tmp_path / clone
        shutil.copytree(PACKAGE_DIR, root / "jaxwheel",
                        ignore=shutil.ignore_patterns("__pycache__", "data"))
        proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                              timeout=300, cwd=root, env={**env, "PYTHONPATH": str(root)})
        assert proc.returncode == 0, proc.stderr[-2000:]
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert runs[0] == {"hits": 0, "misses": 1}  # compiled in the first checkout
    assert runs[1] == {"hits": 1, "misses": 0}  # loaded in the second
    assert list((tmp_path / "cache").glob("*/sim/collision._clearance_kernel-*.nbi"))
