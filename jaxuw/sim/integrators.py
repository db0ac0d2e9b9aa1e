"""Generic explicit integrators of ``x' = f(t, x)`` over pytrees (docs/MODEL.md §4): the reference path of
:mod:`jaxuw.sim.rollout` (the fused kernel, :mod:`jaxuw.sim.kernel`, is the fast path for the methods with
a tableau). Each ``step(f, t, x, dt)`` returns ``(x⁺, aux of the stage at t)``, ``f`` returning ``(ẋ, aux)``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax

from jaxuw.sim.tableau import DP5, QSRK5, SRK4, Tableau


def _axpy(a, x, y):
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)


def _combine(x, dt, ks, weights):
    return jax.tree_util.tree_map(lambda xi, *k: xi + dt * sum(w * kk for w, kk in zip(weights, k)), x, *ks)


def rk4_step(f: Callable, t, x, dt):
    """Classical RK4: x⁺ = x + dt/6 (k1 + 2k2 + 2k3 + k4). Returns (x⁺, aux of the stage at t)."""
    k1, aux = f(t, x)
    k2, _ = f(t + 0.5 * dt, _axpy(0.5 * dt, k1, x))
    k3, _ = f(t + 0.5 * dt, _axpy(0.5 * dt, k2, x))
    k4, _ = f(t + dt, _axpy(dt, k3, x))
    return _combine(x, dt, (k1, k2, k3, k4), (1 / 6, 1 / 3, 1 / 3, 1 / 6)), aux


def explicit_rk_step(f: Callable, t, x, dt, tableau: Tableau = DP5):
    """One step of an explicit Runge–Kutta method given by its Butcher ``tableau``
    (:mod:`jaxuw.sim.tableau`): k_i = f(t + c_i dt, x + dt Σ_j a_ij k_j), x⁺ = x + dt Σ_i b_i k_i.
    Returns (x⁺, aux of the stage at t)."""

    def nonzero(coeffs, ks):
        kept = [(c, k) for c, k in zip(coeffs, ks) if c != 0.0]
        return [k for _, k in kept], [c for c, _ in kept]

    k1, aux = f(t, x)
    ks = [k1]
    for i in range(1, tableau.stages):
        ks.append(f(t + tableau.c[i] * dt, _combine(x, dt, *nonzero(tableau.a[i][:i], ks)))[0])
    return _combine(x, dt, *nonzero(tableau.b, ks)), aux


def heun_step(f: Callable, t, x, dt):
    """Heun's method (explicit trapezoid, order 2)."""
    k1, aux = f(t, x)
    k2, _ = f(t + dt, _axpy(dt, k1, x))
    return _combine(x, dt, (k1, k2), (0.5, 0.5)), aux


def euler_step(f: Callable, t, x, dt):
    """Explicit Euler (order 1)."""
    k1, aux = f(t, x)
    return _axpy(dt, k1, x), aux


INTEGRATORS = {
    "rk4": rk4_step,
    "dp5": explicit_rk_step,
    "srk4": functools.partial(explicit_rk_step, tableau=SRK4),
    "qsrk5": functools.partial(explicit_rk_step, tableau=QSRK5),
    "heun": heun_step,
    "euler": euler_step,
}


class GenericStepper:
    """One step of ``INTEGRATORS[method]`` on ``f(t, x) -> (ẋ, Signals)`` (the reference path): the
    interface of :class:`jaxuw.sim.kernel.FusedStepper` without a time table (``table`` and
    ``method`` are ignored)."""

    has_time_table = False
    store_stage_values = False

    def __init__(self, f: Callable, method: str = "rk4"):
        self.f, self.method, self.integrate = f, method, INTEGRATORS[method]

    def time_table(self, t, h, method=None):
        return None

    def step(self, t, x, h, table=None, method=None):
        """``(x⁺, Signals at t)``."""
        return self.integrate(self.f, t, x, h)

    __call__ = step

    def signals(self, t, x):
        """The Signals at (t, x)."""
        return self.f(t, x)[1]
