"""What a rollout reports: the window metrics, the fitness (eq. 40, with the optional effort term) and the
recorded trace. Shared by the continuous loop (:mod:`jaxuw.sim.rollout`) and the sampled loop
(:mod:`jaxuw.sim.sampled`)."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxuw.control.laws import Signals
from jaxuw.sim.closed_loop import ClosedLoopState, depend_on_gains


class Objectives(NamedTuple):
    """The window's objective terms beyond eq. 40's two maxima (docs/MODEL.md §8), each (n,) per joint;
    t_w = duration − eval_window, the sums over the window's sample instants t_k with weights Δt_k (the
    step h; T_s on the sample clock)."""

    e1_iae: jnp.ndarray  # Σ |e1| Δt, rad·s
    e1_ise: jnp.ndarray  # Σ e1² Δt, rad²·s
    e1_itae: jnp.ndarray  # Σ (t_k − t_w) |e1| Δt, rad·s²
    tau_rms: jnp.ndarray  # RMS of the applied torque, N·m
    tau_variation: jnp.ndarray  # Σ |τ_k − τ_{k−1}| / eval_window over the applied torques, N·m/s
    saturation: jnp.ndarray  # share of the applied samples whose command reached its limit


class Metrics(NamedTuple):
    """Result of a metrics rollout (per instance; leading batch axis under ``vmap``)."""

    max_abs_e1: jnp.ndarray  # (n,) max |e1_j| over the window, rad
    max_abs_ftilde: jnp.ndarray  # (n,) max |f̃_T,j| over the window, N·m
    fitness: jnp.ndarray  # () eq. 40 (+ the effort term), or the weighted terms; +inf when diverged
    diverged: jnp.ndarray  # () bool
    objectives: Objectives | None = None  # the other terms, where the rollout reports them

    def flat(self) -> dict:
        """The fields as one flat dict of arrays: the objective terms beside the maxima where there
        are some (a batch evaluator's rows)."""
        d = self._asdict()
        objectives = d.pop("objectives")
        return d if objectives is None else {**d, **objectives._asdict()}

    def terms(self) -> dict:
        """Every objective term by name (:data:`jaxuw.config.params.TERMS`), each (…, n); needs
        :attr:`objectives`."""
        return {"e1_max": self.max_abs_e1, **self.objectives._asdict(), "do_error": self.max_abs_ftilde}


class Trace(NamedTuple):
    """Recorded samples, each with leading axis of length n_records, and whole-run torque statistics."""

    t: jnp.ndarray
    phi: jnp.ndarray
    dphi: jnp.ndarray
    signals: Signals
    tau_peak: jnp.ndarray  # (n,) max |τ_j| over every grid time (sample) of the run, N·m
    tau_rms: jnp.ndarray  # (n,) RMS of τ_j over the run, N·m
    tau_at_limit: jnp.ndarray | None = None  # (n,) samples whose command reached ±tau_max (sampled loop)


class Recorder(NamedTuple):
    """Trace mode's record slots (host-side, static): iteration k of a rollout's loop writes its sample
    (t_k, φ, φ̇, Signals) to row :meth:`slot` ``(k)`` of a buffer the loop carries (:func:`empty_trace`,
    one row per record, the sample's leaves side by side), so that one loop records each segment at
    its own stride with memory O(records), not O(steps).

    ``parts``: per segment, (its first recorded iteration, its stride, its records, its first slot);
    ``k_final``: the final sample's iteration (slot ``size − 1``; ``None``: not in this loop);
    ``size``: the recorded slots. An iteration that records nothing writes row ``size``, dropped by
    :func:`records`."""

    parts: tuple
    k_final: int | None
    size: int

    def slot(self, k):
        s = jnp.asarray(self.size, jnp.int32)
        for start, every, count, first in self.parts:
            r = k - start
            hit = (r >= 0) & (r < count * every) & (r % every == 0)
            s = jnp.where(hit, first + r // every, s)
        if self.k_final is not None:
            s = jnp.where(k == self.k_final, self.size - 1, s)
        return s

    def write(self, buffer, k, sample):
        """``buffer`` with ``sample`` (a tree shaped like the one :func:`empty_trace` was given) in row
        :meth:`slot` ``(k)``."""
        row = jnp.concatenate([jnp.ravel(v) for v in jax.tree_util.tree_leaves(sample)])
        return jax.lax.dynamic_update_index_in_dim(buffer, row, self.slot(k), 0)


def recorders(grids, one_loop: bool) -> list:
    """The :class:`Recorder` of a loop over the grids ``grids`` = [(k0, steps, record_every), …]
    (``one_loop``: one, over the global iteration numbers 0 … Σ steps) or of each grid's own loop
    (over its own steps; the last holds the final sample). A grid records the steps whose index on
    its own grid (k0 + k) is a multiple of its ``record_every`` (so that a fine segment's samples fall
    on the uniform grid's sample times whatever the switch time), in whole strides (a last, shorter
    stride is not recorded); then the final sample."""
    parts, first, start = [], 0, 0
    for k0, n, every in grids:
        head = min((-k0) % every, n)
        count = (n - head) // every
        parts.append(((start if one_loop else 0) + head, every, count, first))
        first += count
        start += n
    size = first + 1  # and the final sample
    if one_loop:
        return [Recorder(tuple(parts), start, size)]
    last = len(grids) - 1
    return [Recorder((p,), g[1] if i == last else None, size) for i, (p, g) in enumerate(zip(parts, grids))]


def empty_trace(gains, sample_shapes, size: int):
    """A zero buffer of ``size`` + 1 rows (the last the drop row) for samples shaped like
    ``sample_shapes`` (a tree of ``jax.ShapeDtypeStruct`` of one dtype, :func:`jax.eval_shape` of one
    sample), depending on the gains like every carried leaf
    (:func:`~jaxuw.sim.closed_loop.depend_on_gains`)."""
    leaves = jax.tree_util.tree_leaves(sample_shapes)
    zeros = jnp.zeros((size + 1, sum(math.prod(a.shape) for a in leaves)), leaves[0].dtype)
    return depend_on_gains(gains, zeros)


def records(buffer, sample_shapes):
    """The recorded samples of a :func:`empty_trace` buffer, as ``sample_shapes``'s tree with a
    leading axis of records (the drop row removed)."""
    leaves, tree = jax.tree_util.tree_flatten(sample_shapes)
    rows, out, j = buffer[:-1], [], 0
    for a in leaves:
        w = math.prod(a.shape)
        out.append(rows[:, j : j + w].reshape((rows.shape[0], *a.shape)))
        j += w
    return jax.tree_util.tree_unflatten(tree, out)


class RunStats(NamedTuple):
    """Trace mode's torque statistics over the whole run (every sample whose torque is applied)."""

    tau_peak: jnp.ndarray  # (n,) max |τ_j|, N·m
    tau_sumsq: jnp.ndarray  # (n,) Σ w τ_j² (w: the sample's step h, or 1 on the sample clock)
    at_limit: jnp.ndarray | None  # (n,) samples whose command reached its limit (None: no limits)


class WindowSums(NamedTuple):
    """The window's running sums behind :class:`Objectives`, carried where a rollout reports them
    (:func:`objectives_of`): Σ w|e1|, Σ w e1², Σ w t|e1| (w: the sample's weight), Σ |τ_k − τ_{k−1}|,
    the samples at the limit and the samples counted (applied torques in the window), and the last
    applied torque (zero before the first: the actuator at rest)."""

    abs_e1: jnp.ndarray  # (n,)
    sq_e1: jnp.ndarray  # (n,)
    t_abs_e1: jnp.ndarray  # (n,)
    variation: jnp.ndarray  # (n,)
    at_limit: jnp.ndarray  # (n,)
    samples: jnp.ndarray  # (n,), the same count on every joint
    tau_prev: jnp.ndarray  # (n,)


class Observed(NamedTuple):
    """What a rollout has observed of its samples so far, carried by the loop (one type for both clocks,
    :mod:`jaxuw.sim.loop`): the sticky divergence flag, the evaluation window's maxima and Σ w τ² (the
    effort term of the fitness; ``None`` without one) and trace mode's :class:`RunStats` (``None`` in
    metrics mode). A new objective term is a field here, its update in :func:`observe`, and its
    value in :class:`Metrics` (built by :func:`jaxuw.sim.loop.window_metrics`)."""

    diverged: jnp.ndarray  # () bool
    max_abs_e1: jnp.ndarray  # (n,) max |e1_j| over the window's samples so far, rad
    max_abs_ftilde: jnp.ndarray  # (n,) max |f̃_T,j| over the window's samples so far, N·m
    effort: jnp.ndarray | None = None  # (n,) Σ w τ_j² over the window's applied torques
    run: RunStats | None = None
    sums: WindowSums | None = None  # the objective terms' sums (None: not reported)


def initial_observed(
    diverged, zeros, effort: bool = False, run: bool = False, at_limit: bool = False, sums: bool = False
):
    """Nothing observed yet: the flag ``diverged`` (x(0) itself may be bad), and every sum and maximum
    ``zeros`` (shaped like φ); the effort sum if ``effort`` (or ``sums``), the run's statistics if
    ``run`` (with the count at the limit if ``at_limit``), the objective terms' sums if ``sums``."""
    stats = RunStats(zeros, zeros, zeros if at_limit else None) if run else None
    window = WindowSums(*(zeros for _ in WindowSums._fields)) if sums else None
    return Observed(diverged, zeros, zeros, zeros if effort or sums else None, stats, window)


def _observe_sums(s: WindowSums, sig, t, in_window, w, counts, applied, at_limit) -> WindowSums:
    a, tau = jnp.abs(sig.e1), sig.tau
    keep = lambda new, old, when=in_window: jnp.where(when, new, old)  # noqa: E731
    limit = s.at_limit if at_limit is None else keep(s.at_limit + at_limit, s.at_limit, counts)
    return WindowSums(
        keep(s.abs_e1 + w * a, s.abs_e1),
        keep(s.sq_e1 + w * sig.e1**2, s.sq_e1),
        keep(s.t_abs_e1 + w * t * a, s.t_abs_e1),
        keep(s.variation + jnp.abs(tau - s.tau_prev), s.variation, counts),
        limit,
        keep(s.samples + 1.0, s.samples, counts),
        tau if applied is None else jnp.where(applied, tau, s.tau_prev),
    )


def observe(obs: Observed, sig, in_window, weight=None, applied=None, at_limit=None, t=None) -> Observed:
    """Fold one sample's Signals ``sig`` into ``obs`` (the divergence flag apart: the loop's).

    ``in_window``: whether the sample is in the evaluation window (``None``: no sample of this loop is);
    ``weight``: the sample's weight w in the sums of squares (its step h; ``None``: 1); ``applied``:
    whether its torque is applied (``None``: always; the sampled loop's final command is not), which
    gates the effort and the run's statistics; ``at_limit``: the joints whose command reached the
    limit (1.0 or 0.0), counted in the run's statistics; ``t``: the sample's time (for the objective
    terms' sums, where ``obs`` carries them: :class:`WindowSums`)."""
    tau = sig.tau
    sq = None
    if obs.effort is not None or obs.run is not None:
        sq = tau**2 if weight is None else weight * tau**2
    me1, mft, effort = obs.max_abs_e1, obs.max_abs_ftilde, obs.effort
    if in_window is not None:
        me1 = jnp.where(in_window, jnp.maximum(me1, jnp.abs(sig.e1)), me1)
        mft = jnp.where(in_window, jnp.maximum(mft, jnp.abs(sig.ftilde)), mft)
        if effort is not None:
            counts = in_window if applied is None else in_window & applied
            effort = jnp.where(counts, effort + sq, effort)
    run = obs.run
    if run is not None:
        keep = (lambda new, old: new) if applied is None else (lambda new, old: jnp.where(applied, new, old))
        limit = run.at_limit
        if limit is not None:
            limit = keep(limit + at_limit, limit)
        run = RunStats(
            keep(jnp.maximum(run.tau_peak, jnp.abs(tau)), run.tau_peak),
            keep(run.tau_sumsq + sq, run.tau_sumsq),
            limit,
        )
    sums = obs.sums
    if sums is not None:
        window = False if in_window is None else in_window
        counts = window if applied is None else window & applied
        sums = _observe_sums(
            sums, sig, t, window, 1.0 if weight is None else weight, counts, applied, at_limit
        )
    return Observed(obs.diverged, me1, mft, effort, run, sums)


def objectives_of(obs: Observed, tau_rms, sum_scale, duration: float, eval_window: float) -> Objectives:
    """The window's :class:`Objectives` from the sums ``obs`` carries and the window's RMS torque
    ``tau_rms`` (the effort term's, :func:`jaxuw.sim.loop.effort_rms`): the tracking integrals' sums
    times ``sum_scale`` (T_s where each sample counted 1; else 1), (t_k − t_w) taken as t_k − t_w after
    the sum (Σ w t|e1| − t_w Σ w|e1|)."""
    s, t_w = obs.sums, duration - eval_window
    iae = sum_scale * s.abs_e1
    return Objectives(
        iae,
        sum_scale * s.sq_e1,
        sum_scale * s.t_abs_e1 - t_w * iae,
        tau_rms,
        s.variation / eval_window,
        s.at_limit / jnp.maximum(s.samples, 1.0),
    )


def tracking_weights(e1):
    """w = (1, …, 1, 2), shaped like ``e1``: eq. 28's weights of the joints' tracking errors (the last
    joint's counts twice; eq. 40 for two links)."""
    return jnp.ones_like(e1).at[-1].set(2.0)


def rms(sum_of_squares, weight):
    """√(Σ w τ² / Σ w): the RMS of a sampled signal from its weighted sum of squares."""
    return jnp.sqrt(sum_of_squares / weight)


def weighted_terms(terms: dict, weights) -> jnp.ndarray:
    """Σ_term Σ_j c_term,j · term_j: the ``[fitness] terms`` objective (``weights``: (name, per-joint
    weights) pairs, :class:`~jaxuw.config.params.Task`'s ``terms``)."""
    return sum(jnp.sum(jnp.asarray(c, terms[name].dtype) * terms[name]) for name, c in weights)


def fitness(
    max_abs_e1, max_abs_ftilde, diverged, effort_rms=None, effort_weight: float = 0.0, objective=None
):
    """Eq. 40, minimised: Σ_j w_j max|e1_j| + Σ_j max|f̃_T,j| with w = (1, …, 1, 2) (eq. 28), plus
    ``effort_weight`` · Σ_j ``effort_rms``_j (the RMS torque over the window, docs/MODEL.md §7) when the
    weight is > 0; or, where ``objective`` is given (the value of :func:`weighted_terms`), that.

    A diverged or non-finite result is +inf, so it can never be selected as the best.
    """
    if objective is not None:
        fit = objective
    else:
        fit = jnp.sum(tracking_weights(max_abs_e1) * max_abs_e1) + jnp.sum(max_abs_ftilde)
    if effort_weight > 0:
        fit = fit + effort_weight * jnp.sum(effort_rms)
    bad = diverged | ~jnp.isfinite(fit)
    return jnp.where(bad, jnp.inf, fit), bad


def is_bad(x: ClosedLoopState, max_speed):
    """A non-finite state, or |φ̇| above ``max_speed``: the run has blown up."""
    finite = jnp.all(jnp.isfinite(x.phi)) & jnp.all(jnp.isfinite(x.dphi))
    return ~finite | jnp.any(jnp.abs(x.dphi) > max_speed)
