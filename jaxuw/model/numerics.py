r"""Elementary functions of the model in the form XLA fuses best: the one polynomial sin/cos and the
planar norm with a zero gradient at 0.

Every angle of the physics (the joint angles in :mod:`jaxuw.model.two_link`, the reference
trajectory, the nominal model and the current's oscillation) goes through :func:`sincos`, so the
fused step of :mod:`jaxuw.sim.kernel` and the generic path evaluate the same arithmetic.
"""

from __future__ import annotations

import jax.numpy as jnp

# fdlibm's minimax polynomials on [−π/4, π/4] (k_sin.c, k_cos.c) and its two-part π/2 (e_rem_pio2.c)
_SIN = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_COS = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_HI, _PIO2_LO = 1.57079632673412561417e00, 6.07710050650619224932e-11  # π/2 = hi + lo, hi has 33 bits


def sincos(x):
    r"""(sin x, cos x) in plain arithmetic that XLA vectorises and fuses, within 2 ulp of libm for
    |x| ≤ 1e6 (``tests/test_kernel.py::test_sincos_matches_numpy``); NaN for non-finite x.

    XLA on a CPU calls libm's scalar ``sincos`` for float64, once per element of every fusion that
    uses the value (it duplicates cheap element-wise ops into each consumer). Here: k = round(2x/π),
    r = x − k·π/2 in two parts (exact products for |k| < 2²⁰), the fdlibm polynomials for sin r and
    cos r, and the quadrant k mod 4 picks (±sin r, ±cos r). 1e6 rad is 1e5 s at 10 rad/s.
    """
    k = jnp.round(x * _TWO_OVER_PI)
    r = (x - k * _PIO2_HI) - k * _PIO2_LO
    z = r * r
    ps, pc = _SIN[-1], _COS[-1]
    for a, b in zip(_SIN[-2::-1], _COS[-2::-1]):
        ps, pc = a + z * ps, b + z * pc
    s = r + r * z * ps
    c = 1.0 - 0.5 * z + z * z * pc
    q = k - 4.0 * jnp.floor(0.25 * k)  # quadrant 0..3
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    return sin, cos


def norm2(ux, uy):
    """‖(ux, uy)‖ of a planar vector given by its components (element-wise), with a zero (not NaN)
    gradient at 0."""
    sq = ux * ux + uy * uy
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)
