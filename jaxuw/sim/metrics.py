"""What a rollout reports: the window metrics, the fitness (eq. 40, with the optional effort term) and the
recorded trace. Shared by the continuous loop (:mod:`jaxuw.sim.rollout`) and the sampled loop
(:mod:`jaxuw.sim.sampled`)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxuw.sim.closed_loop import ClosedLoopState, Signals


class Metrics(NamedTuple):
    """Result of a metrics rollout (per instance; leading batch axis under ``vmap``)."""

    max_abs_e1: jnp.ndarray  # (n,) max |e1_j| over the window, rad
    max_abs_ftilde: jnp.ndarray  # (n,) max |f̃_T,j| over the window, N·m
    fitness: jnp.ndarray  # () eq. 40 (+ the effort term); +inf when diverged
    diverged: jnp.ndarray  # () bool


class Trace(NamedTuple):
    """Recorded samples, each with leading axis of length n_records, and whole-run torque statistics."""

    t: jnp.ndarray
    phi: jnp.ndarray
    dphi: jnp.ndarray
    signals: Signals
    tau_peak: jnp.ndarray  # (n,) max |τ_j| over every grid time (sample) of the run, N·m
    tau_rms: jnp.ndarray  # (n,) RMS of τ_j over the run, N·m
    tau_at_limit: jnp.ndarray | None = None  # (n,) samples whose command reached ±tau_max (sampled loop)


def tracking_weights(e1):
    """w = (1, …, 1, 2), shaped like ``e1``: eq. 28's weights of the joints' tracking errors (the last
    joint's counts twice; eq. 40 for two links)."""
    return jnp.ones_like(e1).at[-1].set(2.0)


def rms(sum_of_squares, weight):
    """√(Σ w τ² / Σ w): the RMS of a sampled signal from its weighted sum of squares."""
    return jnp.sqrt(sum_of_squares / weight)


def fitness(max_abs_e1, max_abs_ftilde, diverged, effort_rms=None, effort_weight: float = 0.0):
    """Eq. 40, minimised: Σ_j w_j max|e1_j| + Σ_j max|f̃_T,j| with w = (1, …, 1, 2) (eq. 28), plus
    ``effort_weight`` · Σ_j ``effort_rms``_j (the RMS torque over the window, docs/MODEL.md §7) when the
    weight is > 0.

    A diverged or non-finite result is +inf, so it can never be selected as the best.
    """
    fit = jnp.sum(tracking_weights(max_abs_e1) * max_abs_e1) + jnp.sum(max_abs_ftilde)
    if effort_weight > 0:
        fit = fit + effort_weight * jnp.sum(effort_rms)
    bad = diverged | ~jnp.isfinite(fit)
    return jnp.where(bad, jnp.inf, fit), bad


def is_bad(x: ClosedLoopState, max_speed):
    """A non-finite state, or |φ̇| above ``max_speed``: the run has blown up."""
    finite = jnp.all(jnp.isfinite(x.phi)) & jnp.all(jnp.isfinite(x.dphi))
    return ~finite | jnp.any(jnp.abs(x.dphi) > max_speed)
