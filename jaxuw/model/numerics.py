r"""Elementary functions of the model in the form XLA fuses best: the one polynomial sin/cos and the
planar norm with a zero gradient at 0.

Every angle of the physics (the joint angles in :mod:`jaxuw.model.two_link`, the reference
trajectory, the nominal model and the current's oscillation) goes through :func:`sincos`, so the
fused step of :mod:`jaxuw.sim.kernel` and the generic path evaluate the same arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import lax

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


class _Ops(NamedTuple):
    """The arithmetic :func:`sincos` is written in: lax's primitives on a strongly typed float array
    (the operations jnp's operators would record, so the same program and the same bits, at a
    fraction of the tracing cost, which counts because a rollout step traces dozens of sincos), jnp's
    functions and Python constants otherwise (weak types and integers promote as jnp promotes them)."""

    const: Callable
    add: Callable
    sub: Callable
    mul: Callable
    neg: Callable
    eq: Callable
    floor: Callable
    round: Callable
    select: Callable


def _lax_ops(dtype) -> _Ops:
    return _Ops(
        lambda v: np.asarray(v, dtype),
        lax.add,
        lax.sub,
        lax.mul,
        lax.neg,
        lax.eq,
        lax.floor,
        lambda v: lax.round(v, lax.RoundingMethod.TO_NEAREST_EVEN),  # jnp.round's
        lax.select,
    )


_JNP_OPS = _Ops(
    float, jnp.add, jnp.subtract, jnp.multiply, jnp.negative, jnp.equal, jnp.floor, jnp.round, jnp.where
)


def sincos(x):
    r"""(sin x, cos x) in plain arithmetic that XLA vectorises and fuses, within 2 ulp of libm for
    |x| ≤ 1e6 (``tests/test_kernel.py::test_sincos_matches_numpy``); NaN for non-finite x.

    XLA on a CPU calls libm's scalar ``sincos`` for float64, once per element of every fusion that
    uses the value (it duplicates cheap element-wise ops into each consumer). Here: k = round(2x/π),
    r = x − k·π/2 in two parts (exact products for |k| < 2²⁰), the fdlibm polynomials for sin r and
    cos r, and the quadrant k mod 4 picks (±sin r, ±cos r). 1e6 rad is 1e5 s at 10 rad/s.
    """
    x = jnp.asarray(x)
    strong_float = jnp.issubdtype(x.dtype, jnp.floating) and not x.weak_type
    o = _lax_ops(x.dtype) if strong_float else _JNP_OPS
    c_ = o.const
    k = o.round(o.mul(x, c_(_TWO_OVER_PI)))
    r = o.sub(o.sub(x, o.mul(k, c_(_PIO2_HI))), o.mul(k, c_(_PIO2_LO)))
    z = o.mul(r, r)
    ps, pc = c_(_SIN[-1]), c_(_COS[-1])
    for a, b in zip(_SIN[-2::-1], _COS[-2::-1]):
        ps, pc = o.add(c_(a), o.mul(z, ps)), o.add(c_(b), o.mul(z, pc))
    s = o.add(r, o.mul(o.mul(r, z), ps))  # r + r z P_s(z)
    c = o.add(o.sub(c_(1.0), o.mul(c_(0.5), z)), o.mul(o.mul(z, z), pc))  # 1 − z/2 + z² P_c(z)
    q = o.sub(k, o.mul(c_(4.0), o.floor(o.mul(c_(0.25), k))))  # quadrant 0..3
    ns, nc = o.neg(s), o.neg(c)
    at = [o.eq(q, c_(v)) for v in (0.0, 1.0, 2.0)]
    sin = o.select(at[0], s, o.select(at[1], c, o.select(at[2], ns, nc)))
    cos = o.select(at[0], c, o.select(at[1], ns, o.select(at[2], nc, s)))
    return sin, cos


def norm2(ux, uy):
    """‖(ux, uy)‖ of a planar vector given by its components (element-wise), with a zero (not NaN)
    gradient at 0."""
    sq = ux * ux + uy * uy
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)
