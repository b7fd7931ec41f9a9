"""sin and cos of float32 arrays as polynomials XLA:CPU vectorises.

XLA:CPU lowers ``jnp.sin``/``jnp.cos`` of float32 to one scalar libm ``sincosf`` call per element;
in the MPC's batched rollouts (one heading per sequence and step) those calls were ~20 % of the
cost evaluation of the 261 candidates (measured: 0.74 -> 0.58 ms without them). :func:`sin_cos`
computes both with the classic single-precision method (Cephes ``sinf``/``cosf``): Cody-Waite
reduction by pi/2 in three parts, minimax polynomials on [-pi/4, pi/4] and the quadrant's
swap and signs, all element-wise, so it fuses with its neighbours. Error below 2e-7 for |x| up
to 1e4 rad (tested against numpy in float64); float64 inputs use ``jnp.sin``/``jnp.cos`` (the
Ipopt cross-check and the float64 tests compare to 1e-10). Differentiable: the derivative of the
polynomials, not of libm's, equals cos/-sin to float32 rounding.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

# pi/2 = _PIO2_1 + _PIO2_2 + _PIO2_3; _PIO2_1 and _PIO2_2 have few significant bits, so k * part
# is exact in float32 for the k the MPC meets (Cephes sinf's DP1-DP3 times 2).
_PIO2_1 = 1.5703125
_PIO2_2 = 4.837512969970703125e-4
_PIO2_3 = 7.549789948768648e-8
_TWO_OVER_PI = 0.6366197723675814


def sin_cos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(sin x, cos x), element-wise (see the module docstring)."""
    if x.dtype != jnp.float32:
        return jnp.sin(x), jnp.cos(x)
    k = jnp.round(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3  # in [-pi/4, pi/4]
    r2 = r * r
    sin_r = r + r * r2 * (-1.6666654611e-1 + r2 * (8.3321608736e-3 + r2 * -1.9515295891e-4))
    cos_r = 1.0 - 0.5 * r2 + r2 * r2 * (
        4.166664568298827e-2 + r2 * (-1.388731625493765e-3 + r2 * 2.443315711809948e-5))
    quadrant = k.astype(jnp.int32) & 3  # x = k pi/2 + r
    swap = (quadrant & 1) == 1
    sin = jnp.where(swap, cos_r, sin_r)
    cos = jnp.where(swap, sin_r, cos_r)
    sin = jnp.where(quadrant >= 2, -sin, sin)
    cos = jnp.where((quadrant == 1) | (quadrant == 2), -cos, cos)
    return sin, cos
