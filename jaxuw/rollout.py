"""Fixed-step integration of the closed loop with ``lax.scan`` (MODEL.md §4), and the fitness (eq. 40).

Two single-instance modes, both pure and jit-able (``ctrl`` and ``sim`` static):

* :func:`rollout_metrics` carries running maxima over the evaluation window and stores no trajectory:
  memory is O(1) in the duration. This is what the GA evaluates, ``vmap``-ed over a population.
* :func:`rollout_trace` records every ``sim.record_every``-th step for plots.

Samples are taken at the grid times t_k = k·dt, k = 0..n (the final state included); a sample is in
the evaluation window when t_k ≥ duration − eval_window. The signals at t_k come from the first
integrator stage, so they cost nothing extra.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
from jaxuw.closed_loop import AnyGains, ClosedLoopState, Signals, closed_loop_derivative, initial_state
from jaxuw.controller import rbf_centres
from jaxuw.params import Controller, Plant, SimSettings, Task


class Metrics(NamedTuple):
    """Result of a metrics rollout (per instance; leading batch axis under ``vmap``)."""

    max_abs_e1: jnp.ndarray  # (n,) max |e1_j| over the window, rad
    max_abs_ftilde: jnp.ndarray  # (n,) max |f̃_T,j| over the window, N·m
    fitness: jnp.ndarray  # () eq. 40; +inf when diverged
    diverged: jnp.ndarray  # () bool


class Trace(NamedTuple):
    """Recorded samples, each with leading axis of length n_records, and whole-run torque statistics."""

    t: jnp.ndarray
    phi: jnp.ndarray
    dphi: jnp.ndarray
    signals: Signals
    tau_peak: jnp.ndarray  # (n,) max |τ_j| over every grid time of the run, N·m
    tau_rms: jnp.ndarray  # (n,) RMS of τ_j over every grid time of the run, N·m


# --------------------------------------------------------------------------------------- integrators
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


def heun_step(f: Callable, t, x, dt):
    """Heun's method (explicit trapezoid, order 2)."""
    k1, aux = f(t, x)
    k2, _ = f(t + dt, _axpy(dt, k1, x))
    return _combine(x, dt, (k1, k2), (0.5, 0.5)), aux


def euler_step(f: Callable, t, x, dt):
    """Explicit Euler (order 1)."""
    k1, aux = f(t, x)
    return _axpy(dt, k1, x), aux


INTEGRATORS = {"rk4": rk4_step, "heun": heun_step, "euler": euler_step}


# --------------------------------------------------------------------------------------- fitness
def fitness(max_abs_e1, max_abs_ftilde, diverged):
    """Eq. 40, minimised: Σ_j w_j max|e1_j| + Σ_j max|f̃_T,j| with w = (1, …, 1, 2) (eq. 28).

    A diverged or non-finite result is +inf, so it can never be selected as the best.
    """
    w = jnp.ones_like(max_abs_e1).at[-1].set(2.0)
    fit = jnp.sum(w * max_abs_e1) + jnp.sum(max_abs_ftilde)
    bad = diverged | ~jnp.isfinite(fit)
    return jnp.where(bad, jnp.inf, fit), bad


# --------------------------------------------------------------------------------------- rollouts
def _setup(gains, plant, task, ctrl: Controller, sim: SimSettings):
    x0 = initial_state(gains, plant, task, ctrl)
    centres = None if ctrl.kind == "pd" else jnp.asarray(rbf_centres(ctrl, x0.phi.shape[0]), x0.phi.dtype)

    def f(t, x):
        return closed_loop_derivative(t, x, gains, plant, task, ctrl, centres)

    return f, x0, INTEGRATORS[sim.integrator]


def _grid(task: Task, sim: SimSettings):
    n = sim.n_steps(task.duration)
    k_start = int(math.ceil((task.duration - task.eval_window) / sim.dt - 1e-9))
    return n, max(k_start, 0)


def _is_bad(x: ClosedLoopState, max_speed):
    finite = jnp.all(jnp.isfinite(x.phi)) & jnp.all(jnp.isfinite(x.dphi))
    return ~finite | jnp.any(jnp.abs(x.dphi) > max_speed)


def _make_body(f, step, sim: SimSettings, k_start: int, dtype, record: bool):
    """One scan step: integrate, update the sticky divergence flag and the window maxima."""

    def body(carry, k):
        x, bad, me1, mft, torque = carry
        t = k.astype(dtype) * sim.dt
        x_new, sig = step(f, t, x, sim.dt)
        inwin = k >= k_start
        me1 = jnp.where(inwin, jnp.maximum(me1, jnp.abs(sig.e1)), me1)
        mft = jnp.where(inwin, jnp.maximum(mft, jnp.abs(sig.ftilde)), mft)
        out = None
        if record:  # trace mode only: whole-run torque peak and sum of squares, and the samples
            torque = (jnp.maximum(torque[0], jnp.abs(sig.tau)), torque[1] + sig.tau**2)
            out = (t, x.phi, x.dphi, sig)
        return (x_new, bad | _is_bad(x_new, sim.max_speed), me1, mft, torque), out

    return body


def _finish(f, carry, t_end):
    """Add the final sample (t = duration) to the maxima and compute the fitness."""
    x, bad, me1, mft, torque = carry
    _, sig = f(t_end, x)
    me1 = jnp.maximum(me1, jnp.abs(sig.e1))
    mft = jnp.maximum(mft, jnp.abs(sig.ftilde))
    if torque:
        torque = (jnp.maximum(torque[0], jnp.abs(sig.tau)), torque[1] + sig.tau**2)
    fit, bad = fitness(me1, mft, bad)
    return Metrics(me1, mft, fit, bad), (t_end, x.phi, x.dphi, sig), torque


def _start(gains, plant, task, ctrl, sim, record):
    f, x0, step = _setup(gains, plant, task, ctrl, sim)
    n, k_start = _grid(task, sim)
    dtype = x0.phi.dtype
    zeros = jnp.zeros_like(x0.phi)
    carry = (x0, _is_bad(x0, sim.max_speed), zeros, zeros, (zeros, zeros) if record else ())
    return f, step, n, k_start, dtype, carry


def rollout_metrics(gains: AnyGains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings) -> Metrics:
    """Integrate 0 → duration and return the window maxima, fitness (eq. 40) and ``diverged``.

    ``diverged`` is set when any state is non-finite or |φ̇| exceeds ``sim.max_speed`` at any step
    (it is sticky), or when a metric is non-finite.
    """
    f, step, n, k_start, dtype, carry = _start(gains, plant, task, ctrl, sim, record=False)
    body = _make_body(f, step, sim, k_start, dtype, record=False)
    carry, _ = jax.lax.scan(body, carry, jnp.arange(n, dtype=jnp.int32))
    return _finish(f, carry, jnp.asarray(n * sim.dt, dtype))[0]


def rollout_trace(gains: AnyGains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings):
    """Integrate and record (t, φ, φ̇, Signals) at every ``record_every``-th grid time and at the end.

    Returns ``(Trace, Metrics)``; the metrics are computed from every step, exactly as in
    :func:`rollout_metrics`, not from the recorded samples.
    """
    f, step, n, k_start, dtype, carry = _start(gains, plant, task, ctrl, sim, record=True)
    body = _make_body(f, step, sim, k_start, dtype, record=True)
    every = sim.record_every

    def chunk(carry, k0):
        carry, rec = jax.lax.scan(body, carry, k0 + jnp.arange(every, dtype=jnp.int32))
        return carry, jax.tree_util.tree_map(lambda r: r[0], rec)

    n_chunks, rem = divmod(n, every)
    carry, recs = jax.lax.scan(chunk, carry, jnp.arange(n_chunks, dtype=jnp.int32) * every)
    if rem:
        carry, _ = jax.lax.scan(body, carry, n_chunks * every + jnp.arange(rem, dtype=jnp.int32))
    metrics, last, (peak, sumsq) = _finish(f, carry, jnp.asarray(n * sim.dt, dtype))
    t, phi, dphi, sigs = jax.tree_util.tree_map(lambda r, l: jnp.concatenate([r, l[None]]), recs, last)
    return Trace(t, phi, dphi, sigs, peak, jnp.sqrt(sumsq / (n + 1))), metrics


rollout_metrics_jit = jax.jit(rollout_metrics, static_argnames=("ctrl", "sim"))
rollout_trace_jit = jax.jit(rollout_trace, static_argnames=("ctrl", "sim"))


def _batched(gains, plant, task, ctrl, sim):
    return jax.vmap(lambda g: rollout_metrics(g, plant, task, ctrl, sim))(gains)


#: vmap over a batch of gains (leading axis on every leaf), one jit-compiled call.
rollout_metrics_batch = jax.jit(_batched, static_argnames=("ctrl", "sim"))
