"""The one rollout loop of both clocks: a ``lax.scan`` over sample numbers k = 0 … K whose body advances
the closed loop by one step of its clock and folds the sample into what the rollout reports.

As diffrax has one ``diffeqsolve`` with pluggable solvers, jaxuw has one scan body (:class:`Body`) with
a pluggable *advance*: the continuous clock integrates the closed loop one step of its grid
(:class:`jaxuw.sim.rollout.Integrate`: a fused or a generic Runge–Kutta step), the sample clock runs one
sample of the controller's computer and integrates the plant to the next sample under the held torque
(:meth:`jaxuw.sim.sampled.SampledLoop.advance`). Everything else is written once, here and in
:mod:`jaxuw.sim.metrics`: the sticky divergence flag, the window's running statistics
(:func:`~jaxuw.sim.metrics.observe`), a reducer's accumulator, trace mode's records and the final
sample.

Sample k has time t_k = ``clock(k)[0]``; it is in the evaluation window when k ≥ ``k_window``. The last
iteration, k = ``k_final``, is the final sample t_K = duration: its signals count like any window
sample's, its step is taken but not used (the carry after it is one step past the end) and not
checked for divergence.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxuw.control.laws import Signals
from jaxuw.sim.closed_loop import ClosedLoopState, depend_on_gains
from jaxuw.sim.metrics import (
    Metrics,
    Observed,
    Recorder,
    Trace,
    fitness,
    initial_observed,
    is_bad,
    objectives_of,
    observe,
    records,
    rms,
    weighted_terms,
)


class LoopCarry(NamedTuple):
    """The scan's carry, one type for both clocks: the closed loop's state (the true plant state and the
    controller's state at t_k), what the rollout has observed so far, a reducer's accumulator (``()``
    without one), trace mode's record buffer (``None`` in metrics mode), and what only one clock
    carries: the next step's time table (a continuous stepper with one) and the delay line (a sampled
    controller with ``delay_samples > 0``), else ``None``."""

    x: ClosedLoopState
    observed: Observed
    acc: Any = ()
    trace: Any = None
    table: Any = None
    queue: Any = None


class Advance(NamedTuple):
    """One step of a clock from sample k: the state at t_{k+1}, the Signals at t_k (their ``tau`` the
    torque applied from t_k), whether each joint's command reached its limit (``None`` without
    limits), and the carry's next time table and delay line."""

    x: ClosedLoopState
    signals: Signals
    at_limit: Any = None
    table: Any = None
    queue: Any = None


class Body:
    """The scan body of every rollout: ``advance(carry, k, t, h, method) -> Advance`` one step of the clock
    ``clock(k) -> (t_k, h, method)``, then :func:`~jaxuw.sim.metrics.observe` the sample, fold it into
    the accumulator with ``reduce(acc, signals, in_window, h)``, write it with ``record`` (a
    :class:`~jaxuw.sim.metrics.Recorder`) and update the divergence flag.

    ``k_window``: the first in-window sample (``None``: this loop has none). ``k_final``: the final
    sample's number (``None``: the loop ends at a step, a continuous segment before the last).
    ``final_applied``: whether the final sample's torque counts in the effort and torque statistics
    (the continuous loop's τ(T) is the controller's output at the final state; the sampled loop's
    final command is never applied). ``weighted``: the sums weight each sample by its step h (the
    continuous grid, whose steps differ between segments); else each sample counts once (the sample
    clock's steps are all T_s: the same RMS). Run it with :func:`scan`."""

    def __init__(
        self,
        advance: Callable,
        clock: Callable,
        k_window: int | None,
        max_speed,
        record: Recorder | None = None,
        reduce: Callable | None = None,
        k_final: int | None = None,
        final_applied: bool = True,
        weighted: bool = True,
    ):
        self.advance, self.clock, self.k_window, self.max_speed = advance, clock, k_window, max_speed
        self.record, self.reduce, self.k_final = record, reduce, k_final
        self.final_applied, self.weighted = final_applied, weighted

    def start(self, carry: LoopCarry, k) -> LoopCarry:
        """The carry before sample k (the first of a scan): the advance's own set-up (``advance.start``,
        where it has one: a continuous stepper's time table)."""
        start = getattr(self.advance, "start", None)
        return carry if start is None else start(carry, k)

    def __call__(self, carry: LoopCarry, k):
        t, h, method = self.clock(k)
        a = self.advance(carry, k, t, h, method)
        before_end = None if self.k_final is None else k < self.k_final
        applied = None if self.final_applied else before_end
        in_window = None if self.k_window is None else k >= self.k_window
        observed = observe(
            carry.observed, a.signals, in_window, h if self.weighted else None, applied, a.at_limit, t
        )
        acc = carry.acc
        if self.reduce is not None:
            acc = self.reduce(acc, a.signals, False if in_window is None else in_window, h)
        trace = carry.trace
        if self.record is not None:
            trace = self.record.write(trace, k, (t, carry.x.phi, carry.x.dphi, a.signals))
        blown_up = is_bad(a.x, self.max_speed)
        if before_end is not None:  # the final sample's step goes past the end
            blown_up = blown_up & before_end
        observed = observed._replace(diverged=observed.diverged | blown_up)
        return LoopCarry(a.x, observed, acc, trace, a.table, a.queue), None


def initial_carry(
    gains,
    x0: ClosedLoopState,
    max_speed,
    acc_like: int = 0,
    effort: bool = False,
    run: bool = False,
    at_limit: bool = False,
    queue=None,
    sums: bool = False,
) -> LoopCarry:
    """The carry at t = 0: x(0), nothing observed yet (:func:`~jaxuw.sim.metrics.initial_observed`:
    the window's effort sum if ``effort``, trace mode's torque statistics if ``run``, with the count
    at the limit if ``at_limit``, the objective terms' sums if ``sums``), ``acc_like`` accumulators
    shaped like φ (zeros) and the delay line ``queue``; every carried leaf depends on the gains
    (:func:`~jaxuw.sim.closed_loop.depend_on_gains`)."""
    x0, zeros, queue = depend_on_gains(gains, (x0, jnp.zeros_like(x0.phi), queue))
    observed = initial_observed(is_bad(x0, max_speed), zeros, effort, run, at_limit, sums)
    return LoopCarry(x0, observed, tuple(zeros for _ in range(acc_like)), queue=queue)


def scan(body: Body, carry: LoopCarry, ks, checkpoint: bool = False):
    """``lax.scan(body, carry, ks)`` over the sample numbers ``ks`` (a non-empty int32 range), the carry
    set up for the first (:meth:`Body.start`); ``checkpoint=True`` scans ``jax.checkpoint(body)``
    (reverse mode stores only the carry per step)."""
    fn = jax.checkpoint(body) if checkpoint else body
    return jax.lax.scan(fn, body.start(carry, ks[0]), ks)


def effort_rms(carry: LoopCarry, weight: float):
    """The window's RMS torque per joint, (Σ w τ² / ``weight``)^½ (``None`` where the carry has no
    effort sum)."""
    effort = carry.observed.effort
    return None if effort is None else rms(effort, weight)


def window_metrics(carry: LoopCarry, task, weight: float = 1.0, sum_scale: float = 1.0) -> Metrics:
    """The metrics of a carry that has observed every window sample, the final one included: the
    fitness (eq. 40 with ``task.effort_weight`` times the window's RMS torque, :func:`effort_rms`; or
    ``task.terms``' weighted terms), and the objective terms where the carry has their sums
    (:func:`~jaxuw.sim.metrics.objectives_of`, with ``sum_scale`` and the window's ``weight``)."""
    o, tau_rms = carry.observed, effort_rms(carry, weight)
    objectives = None
    if o.sums is not None:
        objectives = objectives_of(o, tau_rms, sum_scale, task.duration, task.eval_window)
    m = Metrics(o.max_abs_e1, o.max_abs_ftilde, None, None, objectives)
    objective = weighted_terms(m.terms(), task.terms) if task.terms else None
    fit, bad = fitness(o.max_abs_e1, o.max_abs_ftilde, o.diverged, tau_rms, task.effort_weight, objective)
    return m._replace(fitness=fit, diverged=bad)


def trace_of(carry: LoopCarry, sample_shapes, run_weight) -> Trace:
    """The :class:`~jaxuw.sim.metrics.Trace` of a trace-mode carry: its records (shaped like
    ``sample_shapes``: t, φ, φ̇, Signals) and the whole run's torque peak, RMS (Σ w τ² / ``run_weight``)^½
    and samples at the limit."""
    t, phi, dphi, sigs = records(carry.trace, sample_shapes)
    run = carry.observed.run
    return Trace(t, phi, dphi, sigs, run.tau_peak, rms(run.tau_sumsq, run_weight), run.at_limit)
