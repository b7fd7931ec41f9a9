"""jaxwheel: dual-quaternion SLERP-MPC navigation for a robotic wheelchair, in JAX."""

__version__ = "0.1.0"
