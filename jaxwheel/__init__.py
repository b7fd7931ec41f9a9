"""jaxwheel: dual-quaternion SLERP-MPC navigation for a robotic wheelchair, in JAX."""

try:  # written by setuptools-scm at install time, from git (jaxwheel.provenance has the rest)
    from jaxwheel._version import version as __version__
except ImportError:  # a source tree that was never installed
    __version__ = "0.0.0+unknown"
