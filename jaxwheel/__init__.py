"""jaxwheel: dual-quaternion SLERP-MPC navigation for a robotic wheelchair, in JAX."""

try:  # written by setuptools-scm at install time, from git (jaxwheel.provenance has the rest)
    from jaxwheel._version import version as __version__
except ImportError:  # a source tree that was never installed
    __version__ = "0.0.0+unknown"

# Numba's cache for the package's kernels, keyed on the whole source tree (jaxwheel.numba_cache
# explains); installed before any module decorates a kernel (~0.15 s of import, numba's own).
from jaxwheel import numba_cache as _numba_cache  # noqa: E402

_numba_cache.install()
