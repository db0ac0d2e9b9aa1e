"""The tracking task: the desired joint trajectory (docs/MODEL.md §2)."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
from jax import lax

from jaxuw.config.params import Task
from jaxuw.model.numerics import sincos


class Reference(NamedTuple):
    """Desired position, velocity and acceleration at one time, each of shape (n,)."""

    phi: jnp.ndarray
    dphi: jnp.ndarray
    ddphi: jnp.ndarray


def spline_moments(t, y):
    """Second derivatives M (K, n) of the clamped cubic spline through (t_k, y_k), zero end velocities.

    Interior rows: h_{k−1} M_{k−1} + 2(h_{k−1} + h_k) M_k + h_k M_{k+1} = 6(Δ_k − Δ_{k−1}), Δ_k = (y_{k+1} − y_k)/h_k;
    ends: 2h_0 M_0 + h_0 M_1 = 6Δ_0 and h_{K−2} M_{K−2} + 2h_{K−2} M_{K−1} = −6Δ_{K−2} (y′ = 0 there).
    The system is tridiagonal, symmetric and strictly diagonally dominant (each diagonal entry is
    twice its row's off-diagonal sum), so the Thomas algorithm solves it without pivoting: two
    `lax.scan` sweeps of K − 1 steps, done once per rollout (:func:`prepare`). It uses no LAPACK
    call, which keeps a compiled waypoint rollout free of custom calls (the program cache refuses
    those, :func:`jaxuw.run.compile_cache.store_program`).
    """
    t, y = jnp.asarray(t), jnp.asarray(y)
    h = jnp.diff(t)
    slope = jnp.diff(y, axis=0) / h[:, None]
    zero = jnp.zeros((1,), h.dtype)
    diag = 2.0 * (jnp.concatenate([zero, h]) + jnp.concatenate([h, zero]))  # (K,)
    upper = jnp.concatenate([h, zero])  # row k's entry in column k + 1 (none in the last row)
    r = jnp.concatenate([6.0 * slope[:1], 6.0 * (slope[1:] - slope[:-1]), -6.0 * slope[-1:]], axis=0)

    def forward(carry, row):  # eliminate row k's sub-diagonal entry h_{k−1} with row k − 1
        c_prev, d_prev = carry
        sub, b, c, d = row
        w = b - sub * c_prev
        out = (c / w, (d - sub * d_prev) / w)
        return out, out

    first = (upper[0] / diag[0], r[0] / diag[0])
    _, (cs, ds) = lax.scan(forward, first, (h, diag[1:], upper[1:], r[1:]))
    cs, ds = jnp.concatenate([first[0][None], cs]), jnp.concatenate([first[1][None], ds], axis=0)

    def backward(x_next, row):  # x_k = d′_k − c′_k x_{k+1}
        c, d = row
        x = d - c * x_next
        return x, x

    _, xs = lax.scan(backward, ds[-1], (cs[:-1], ds[:-1]), reverse=True)
    return jnp.concatenate([xs, ds[-1:]], axis=0)


def prepare(task: Task) -> Task:
    """``task`` with its spline computed (waypoints only; otherwise ``task`` itself). The rollouts call
    it once, outside the scan, so each step only evaluates polynomials."""
    if task.trajectory != "waypoints" or task.spline is not None:
        return task
    return dataclasses.replace(task, spline=spline_moments(task.waypoint_t, task.waypoint_phi))


def _spline_reference(task: Task, t) -> Reference:
    tk, y = jnp.asarray(task.waypoint_t), jnp.asarray(task.waypoint_phi)
    M = task.spline if task.spline is not None else spline_moments(tk, y)
    inside = (t >= tk[0]) & (t <= tk[-1])
    tc = jnp.clip(t, tk[0], tk[-1])
    k = jnp.clip(jnp.searchsorted(tk, tc, side="right") - 1, 0, tk.shape[0] - 2)
    h = tk[k + 1] - tk[k]
    tau = tc - tk[k]
    m0, m1, y0, y1 = M[k], M[k + 1], y[k], y[k + 1]
    b = (y1 - y0) / h - h * (2.0 * m0 + m1) / 6.0
    cubic = (m1 - m0) / (6.0 * h)
    phi = y0 + tau * (b + tau * (0.5 * m0 + tau * cubic))
    dphi = b + tau * (m0 + 3.0 * cubic * tau)
    ddphi = m0 + 6.0 * cubic * tau
    return Reference(phi, jnp.where(inside, dphi, 0.0), jnp.where(inside, ddphi, 0.0))


def desired_trajectory(task: Task, t) -> Reference:
    """φ_d = o + a sin(ωt + p), φ̇_d = aω cos(ωt + p), φ̈_d = −aω² sin(ωt + p) (analytic); or, with
    ``task.trajectory = "waypoints"``, the clamped cubic spline through the waypoints and its exact
    derivatives (held at the last waypoint after its time, at rest).

    The defaults give the paper's φ_d = (3 sin 0.5t, 3 cos 0.5t).
    """
    if task.trajectory == "waypoints":
        return _spline_reference(task, t)
    a, w = jnp.asarray(task.amplitude), jnp.asarray(task.frequency)
    arg = w * t + jnp.asarray(task.phase)
    s, c = sincos(arg)
    return Reference(jnp.asarray(task.offset) + a * s, a * w * c, -a * w * w * s)


def initial_condition(task: Task):
    """(φ(0), φ̇(0)): φ(0) = φ_d(0) unless ``task.phi0`` is given [docs/MODEL.md decision]."""
    ref = desired_trajectory(task, 0.0)
    phi0 = ref.phi if task.phi0 is None else jnp.asarray(task.phi0, dtype=ref.phi.dtype)
    return phi0, jnp.asarray(task.dphi0, dtype=ref.phi.dtype)
