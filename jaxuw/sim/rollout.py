"""Fixed-step integration of the closed loop with ``lax.scan`` (docs/MODEL.md §4), and the fitness (eq. 40).

Two single-instance modes, both pure and jit-able (``ctrl`` and ``sim`` static):

* :func:`rollout_metrics` carries running maxima over the evaluation window and stores no trajectory:
  memory is O(1) in the duration. This is what the GA evaluates, ``vmap``-ed over a population.
* :func:`rollout_trace` records a sample every ``sim.record_every·sim.dt`` seconds for plots.

Samples are taken at the grid times t_k of :func:`time_grid`'s segments (the final state included); a sample is in
the evaluation window when t_k ≥ duration − eval_window. The signals at t_k come from the first
integrator stage, so they cost nothing extra. The final sample (t = duration) is the loop's last
iteration, whose step is not taken, and trace mode writes its records into buffers the loop carries
(:class:`~jaxuw.sim.metrics.Recorder`), so that a program holds one copy of the step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxuw.control.controller import rbf_centres
from jaxuw.model.task import prepare
from jaxuw.params import Controller, Plant, SimSettings, Task
from jaxuw.sim import kernel, sampled
from jaxuw.sim.closed_loop import (
    AnyGains,
    ClosedLoopState,
    closed_loop_derivative,
    depend_on_gains,
    initial_state,
)
from jaxuw.sim.integrators import GenericStepper
from jaxuw.sim.metrics import Metrics, Recorder, Trace, empty_trace, fitness, is_bad, recorders, records, rms
from jaxuw.sim.tableau import TABLEAUX


# --------------------------------------------------------------------------------------- rollouts
class Segment(NamedTuple):
    """A stretch of the time grid integrated at one fixed step (host-side, static).

    Step k of the segment goes from t_k = (k0 + k)·h to t_k + h; its sample (the signals at t_k) is in
    the evaluation window when k >= ``k_window``. ``record_every``: trace-mode sampling stride.
    """

    k0: int  # index of the segment's first grid time on its own grid (t_0 = k0·h)
    h: float  # step, s
    n: int  # steps
    k_window: int  # first step whose sample is in the window (n: none)
    record_every: int
    integrator: str = "rk4"  # sim.integrator (uniform), sim.coarse_integrator or sim.window_integrator


def _record_stride(sim: SimSettings, h: float) -> int:
    """Trace-mode stride on a grid of step h: one sample every ``record_every·dt`` seconds."""
    return max(1, int(round(sim.record_every * sim.dt / h)))


def time_grid(task: Task, sim: SimSettings):
    """The rollout's segments for ``sim.policy`` (docs/guide/accuracy.md).

    ``"uniform"``: one segment of ``sim.integrator`` steps of ``sim.dt`` (0 → duration), the reference.
    ``"multirate"`` (default): ``sim.coarse_integrator`` steps of h from 0 up to the last coarse grid
    time t_s <= duration − eval_window − ``sim.switch_margin``, then ``sim.window_integrator`` steps of
    ``sim.window_dt`` to the end; h is the largest whole multiple of ``window_dt`` not above
    ``sim.coarse_dt``, so the second segment continues the coarse grid's times. With no room for a
    coarse step (or h = window_dt) it is one segment of window steps.
    """
    if sim.policy != "multirate":
        n, k_start = uniform_grid(task, sim)
        return (Segment(0, sim.dt, n, k_start, _record_stride(sim, sim.dt), sim.integrator),)
    hw = sim.window_dt
    n_total, k_start = _grid(task, hw)
    ratio = int(math.floor(sim.coarse_dt / hw + 1e-9))
    t_switch = task.duration - task.eval_window - sim.switch_margin
    n_coarse = int(math.floor(t_switch / (ratio * hw) + 1e-9)) if ratio > 1 else 0
    segments, k0 = [], 0
    if n_coarse >= 1:
        h = ratio * hw
        segments.append(Segment(0, h, n_coarse, n_coarse, _record_stride(sim, h), sim.coarse_integrator))
        k0 = n_coarse * ratio
    segments.append(
        Segment(k0, hw, n_total - k0, max(k_start - k0, 0), _record_stride(sim, hw), sim.window_integrator)
    )
    return tuple(segments)


def steps_per_rollout(task: Task, sim: SimSettings) -> int:
    """Total integrator steps of one rollout under ``sim.policy``."""
    return sum(seg.n for seg in time_grid(task, sim))


class RolloutCarry(NamedTuple):
    """The scan's carry: the closed loop's state, the sticky divergence flag, the window maxima, a
    reducer's accumulator (``()`` without one), the next step's time table (``None`` for a
    stepper without one), the window's Σ h τ² of the fitness's effort term (``None`` without one)
    and trace mode's record buffers (t, φ, φ̇, Signals) (``None`` in metrics mode)."""

    x: ClosedLoopState
    diverged: jnp.ndarray
    max_abs_e1: jnp.ndarray
    max_abs_ftilde: jnp.ndarray
    acc: Any = ()
    table: Any = None
    effort: Any = None
    trace: Any = None


def fused_applies(plant: Plant, ctrl: Controller, sim: SimSettings, methods) -> bool:
    """Whether the fused step covers this configuration for every method of ``methods``."""
    return all(kernel.applies(plant, ctrl, dataclasses.replace(sim, integrator=n)) for n in methods)


def make_stepper(gains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings, methods, centres):
    """The stepper of ``methods`` (a method name, or a tuple of them for a switched step): a
    :class:`~jaxuw.sim.kernel.FusedStepper` where :func:`jaxuw.sim.kernel.applies` to every method,
    else a :class:`~jaxuw.sim.integrators.GenericStepper` on :func:`closed_loop_derivative` (one method only)."""
    names = (methods,) if isinstance(methods, str) else tuple(methods)
    if fused_applies(plant, ctrl, sim, names):
        return kernel.FusedStepper(gains, plant, task, ctrl, centres, methods, sim.stage_values == "stored")
    if len(names) != 1:
        raise ValueError(f"a switched step needs the fused kernel for every method (got {names})")

    def f(t, x):
        return closed_loop_derivative(t, x, gains, plant, task, ctrl, centres)

    return GenericStepper(f, names[0])


def prepared(gains, plant, task, ctrl: Controller):
    """(the task with a waypoint spline solved once, not at every step; x(0); the RBF centres or None)."""
    task = prepare(task)
    x0 = initial_state(gains, plant, task, ctrl)
    centres = None if ctrl.kind == "pd" else jnp.asarray(rbf_centres(ctrl, x0.phi.shape[0]), x0.phi.dtype)
    return task, x0, centres


def step_and_initial_state(
    gains, plant, task, ctrl: Controller, sim: SimSettings, integrator: str | None = None
):
    """(the stepper of ``integrator`` (default ``sim.integrator``), x(0)) (:func:`make_stepper`)."""
    task, x0, centres = prepared(gains, plant, task, ctrl)
    return make_stepper(gains, plant, task, ctrl, sim, integrator or sim.integrator, centres), x0


def _grid(task: Task, h: float):
    """(steps, first in-window step) of a grid of step h from 0 to ``task.duration``."""
    n = int(round(task.duration / h))
    k_start = int(math.ceil((task.duration - task.eval_window) / h - 1e-9))
    return n, max(k_start, 0)


def uniform_grid(task: Task, sim: SimSettings):
    """(steps, first in-window step) of the uniform grid of ``sim.dt`` (the gradient surrogate's)."""
    return _grid(task, sim.dt)


def segment_clock(seg: Segment, dtype):
    """k ↦ (t_k, h, method) on one segment: t_k = (k0 + k)·h, its fixed step h and method ``None``."""
    return lambda k: ((k + seg.k0).astype(dtype) * seg.h, seg.h, None)


def switched_clock(segments, dtype):
    """k ↦ (t_k, h, method) of the whole multirate grid as one loop: step k belongs to the segment whose
    range of steps holds it, and takes that segment's step h, time t_k = (k0 + k')·h (k' its number
    within the segment: the times of :func:`segment_clock`) and method (the switched step's tableau
    index). Returns (clock, total steps, the global index of each segment's first step)."""
    starts = [0]
    for seg in segments:
        starts.append(starts[-1] + seg.n)

    def clock(k):
        i = sum((k >= starts[j]).astype(jnp.int32) for j in range(1, len(segments)))
        pick = lambda vals: jnp.select([i == j for j in range(len(vals) - 1)], vals[:-1], vals[-1])  # noqa: E731
        local = (
            k
            - jnp.asarray(starts[:-1], jnp.int32)[i]
            + jnp.asarray([seg.k0 for seg in segments], jnp.int32)[i]
        )
        h = pick([jnp.asarray(seg.h, dtype) for seg in segments])
        return local.astype(dtype) * h, h, i

    return clock, starts[-1], starts


class Body:
    """One scan step of a rollout: integrate, update the sticky divergence flag and the window maxima,
    and fold the step's signals into the carry's accumulator with ``reduce(acc, sig, in_window, h)``.

    The one scan body of every rollout: metrics (``reduce=None``), trace (:func:`torque_statistics`,
    and the samples written to the carry's buffers by ``record``, a :class:`~jaxuw.sim.metrics.Recorder`),
    the gradient surrogate's p-sums (:mod:`jaxuw.sim.gradient`) and the multirate grid as one loop (a
    :func:`switched_clock`). ``clock(k) -> (t, h, method)``;
    samples of steps k ≥ ``k_window`` are in the evaluation window (``None``: none). Run it with
    :func:`scan_segment`.

    A stepper with a time table gets its time functions from the carry, computed at the end of the
    step before: a value that crosses the loop boundary is stored once, where one computed inside the
    step would be recomputed by XLA in every fusion that reads it. The values are the same.

    A carry with an ``effort`` sum (``task.effort_weight > 0``) adds h τ² of each window sample to it.

    ``k_final``: the number of the iteration at t = duration, the final sample (scan the step numbers
    up to and including it): its signals count like any window sample's, its step's state is not
    checked for divergence, and the carry's state after it is not used (it is one step past the end).
    ``None``: the scan ends at the last step (a segment before the last)."""

    def __init__(
        self,
        stepper,
        clock: Callable,
        k_window: int | None,
        sim: SimSettings,
        record: Recorder | None = None,
        reduce: Callable | None = None,
        k_final: int | None = None,
    ):
        self.stepper, self.clock, self.k_window, self.max_speed = stepper, clock, k_window, sim.max_speed
        self.record, self.reduce, self.k_final = record, reduce, k_final

    def initial_table(self, k):
        return self.stepper.time_table(*self.clock(k)) if self.stepper.has_time_table else None

    def __call__(self, carry: RolloutCarry, k):
        t, h, method = self.clock(k)
        x_new, sig = self.stepper.step(t, carry.x, h, carry.table, method)
        me1, mft, effort, inwin = carry.max_abs_e1, carry.max_abs_ftilde, carry.effort, False
        if self.k_window is not None:
            inwin = k >= self.k_window
            me1 = jnp.where(inwin, jnp.maximum(me1, jnp.abs(sig.e1)), me1)
            mft = jnp.where(inwin, jnp.maximum(mft, jnp.abs(sig.ftilde)), mft)
            if effort is not None:
                effort = jnp.where(inwin, effort + h * sig.tau**2, effort)
        acc = carry.acc if self.reduce is None else self.reduce(carry.acc, sig, inwin, h)
        trace = carry.trace
        if self.record is not None:
            trace = self.record.write(trace, k, (t, carry.x.phi, carry.x.dphi, sig))
        blown_up = is_bad(x_new, self.max_speed)
        if self.k_final is not None:  # the final sample's step goes past the end
            blown_up = blown_up & (k < self.k_final)
        bad = carry.diverged | blown_up
        table = self.initial_table(k + 1)
        return RolloutCarry(x_new, bad, me1, mft, acc, table, effort, trace), None


def make_body(
    stepper,
    seg: Segment,
    sim: SimSettings,
    dtype,
    record: Recorder | None = None,
    reduce: Callable | None = None,
    final: bool = False,
) -> Body:
    """The :class:`Body` of one segment (its clock, its window); ``final``: the segment ends at
    t = duration and its scan runs ``seg.n + 1`` iterations, the last the final sample."""
    last = seg.n if final else seg.n - 1  # the last iteration's step number
    return Body(
        stepper,
        segment_clock(seg, dtype),
        seg.k_window if seg.k_window <= last else None,
        sim,
        record,
        reduce,
        seg.n if final else None,
    )


def switched_stepper(gains, plant, task, ctrl, sim: SimSettings, segments):
    """The fused kernel's switched stepper over ``segments`` (a :class:`~jaxuw.sim.kernel.FusedStepper`
    with a tuple of methods), or ``None`` where one loop does not apply: ``sim.one_loop`` off, a single
    segment, a segment the kernel does not cover, or methods of different stage counts."""
    names = tuple(seg.integrator for seg in segments)
    if (
        not sim.one_loop
        or len(segments) < 2
        or not fused_applies(plant, ctrl, sim, names)
        or len({TABLEAUX[n].stages for n in names}) > 1
    ):
        return None
    task, _, centres = prepared(gains, plant, task, ctrl)
    return make_stepper(gains, plant, task, ctrl, sim, names, centres)


def make_switched_body(
    stepper, segments, sim: SimSettings, dtype, record: Recorder | None = None, reduce: Callable | None = None
):
    """The :class:`Body` of the whole multirate grid as one loop (a switched ``stepper``): the window
    maxima are those of the last segment's in-window steps and the final sample (the others have
    none: checked); ``record``: trace mode's one-loop recorder (:func:`grid_recorders`). The values
    of one loop per segment within rounding (tested to 1e-9). Returns (body, total steps n): scan the
    step numbers 0 … n, the last the final sample."""
    if any(seg.k_window < seg.n for seg in segments[:-1]):
        raise ValueError("make_switched_body: only the last segment may hold window samples")
    clock, n, starts = switched_clock(segments, dtype)
    k_window = starts[-2] + min(segments[-1].k_window, segments[-1].n)
    return Body(stepper, clock, k_window, sim, record, reduce, k_final=n), n


def grid_recorders(segments, one_loop: bool) -> list:
    """Trace mode's recorders (:func:`~jaxuw.sim.metrics.recorders`) of ``segments``: one for the one
    loop over all of them, or one per segment's loop."""
    return recorders([(seg.k0, seg.n, seg.record_every) for seg in segments], one_loop)


def scan_segment(body: Body, carry: RolloutCarry, ks, checkpoint: bool = False):
    """``lax.scan(body, carry, ks)`` over the step numbers ``ks`` (a non-empty int32 range), with the
    carry's time table set to that of the first step; ``checkpoint=True`` scans ``jax.checkpoint(body)``
    (reverse mode stores only the carry per step)."""
    fn = jax.checkpoint(body) if checkpoint else body
    return jax.lax.scan(fn, carry._replace(table=body.initial_table(ks[0])), ks)


def torque_statistics(acc, sig, in_window, h):
    """Trace mode's reducer: the whole run's torque peak and time-weighted sum of squares (each sample
    weighted by its step h: a time average, the plain mean on a uniform grid)."""
    return jnp.maximum(acc[0], jnp.abs(sig.tau)), acc[1] + h * sig.tau**2


def window_weight(segments) -> float:
    """Σ h over the evaluation window's samples (the last segment's window steps and the final sample):
    the denominator of the effort term's time-weighted RMS."""
    last = segments[-1]
    return (max(last.n - last.k_window, 0) + 1) * last.h


def window_metrics(carry: RolloutCarry, effort_weight: float = 0.0, weight: float = 1.0) -> Metrics:
    """The metrics of a carry whose maxima hold every window sample, the final one included: the
    fitness, with ``effort_weight`` times the window's RMS torque (Σ h τ² / ``weight``)^½ where the
    carry has an effort sum."""
    effort = None if carry.effort is None else rms(carry.effort, weight)
    fit, bad = fitness(carry.max_abs_e1, carry.max_abs_ftilde, carry.diverged, effort, effort_weight)
    return Metrics(carry.max_abs_e1, carry.max_abs_ftilde, fit, bad)


def initial_carry(
    gains, x0: ClosedLoopState, sim: SimSettings, acc_like: int = 0, effort: bool = False
) -> RolloutCarry:
    """The carry at t = 0 with ``acc_like`` accumulators shaped like φ (zeros), and an effort sum (zeros)
    if ``effort``; every carried leaf depends on the gains (:func:`~jaxuw.sim.closed_loop.depend_on_gains`)."""
    x0, zeros = depend_on_gains(gains, (x0, jnp.zeros_like(x0.phi)))
    return RolloutCarry(
        x0,
        is_bad(x0, sim.max_speed),
        zeros,
        zeros,
        tuple(zeros for _ in range(acc_like)),
        None,
        zeros if effort else None,
    )


def _start(gains, plant, task, ctrl, sim, record):
    """The segments, each with its stepper, the dtype and the initial carry."""
    segments = time_grid(task, sim)
    steppers = {}
    for seg in segments:
        if seg.integrator not in steppers:
            steppers[seg.integrator], x0 = step_and_initial_state(
                gains, plant, task, ctrl, sim, seg.integrator
            )
    carry = initial_carry(gains, x0, sim, 2 if record else 0, effort=task.effort_weight > 0)
    return [(seg, steppers[seg.integrator]) for seg in segments], x0.phi.dtype, carry


def rollout_metrics(gains: AnyGains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings) -> Metrics:
    """Integrate 0 → duration on :func:`time_grid` and return the window maxima, fitness (eq. 40) and
    ``diverged``.

    ``diverged`` is set when any state is non-finite or |φ̇| exceeds ``sim.max_speed`` at any step
    (it is sticky), or when a metric is non-finite. A sampled controller (``ctrl.rate_hz > 0``) runs
    the sampled loop instead: :func:`jaxuw.sim.sampled.rollout_metrics`.
    """
    if ctrl.sampled:
        return sampled.rollout_metrics(gains, plant, task, ctrl, sim)
    segments, dtype, carry = _start(gains, plant, task, ctrl, sim, record=False)
    effort = (task.effort_weight, window_weight([seg for seg, _ in segments]))
    one = switched_stepper(gains, plant, task, ctrl, sim, [seg for seg, _ in segments])
    if one is not None:  # one loop over every segment: XLA compiles the step once
        body, n = make_switched_body(one, [seg for seg, _ in segments], sim, dtype)
        carry, _ = scan_segment(body, carry, jnp.arange(n + 1, dtype=jnp.int32))  # + the final sample
        return window_metrics(carry, *effort)
    for i, (seg, stepper) in enumerate(segments):
        final = i == len(segments) - 1  # the last segment's scan ends with the final sample
        body = make_body(stepper, seg, sim, dtype, final=final)
        carry, _ = scan_segment(body, carry, jnp.arange(seg.n + final, dtype=jnp.int32))
    return window_metrics(carry, *effort)


def rollout_trace(gains: AnyGains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings):
    """Integrate and record (t, φ, φ̇, Signals) at the grid times whose index on their segment's grid is
    a multiple of its ``record_every`` (about every ``sim.record_every·dt`` seconds, on the uniform
    run's sample times where the segment's step divides that interval), and at the end
    (:func:`grid_recorders`).

    Returns ``(Trace, Metrics)``; the metrics are computed from every step, exactly as in
    :func:`rollout_metrics` (the same loop, with records), not from the recorded samples. ``tau_rms``
    is the time-weighted RMS over every grid time. A sampled controller runs
    :func:`jaxuw.sim.sampled.rollout_trace`.
    """
    if ctrl.sampled:
        return sampled.rollout_trace(gains, plant, task, ctrl, sim)
    segments, dtype, carry = _start(gains, plant, task, ctrl, sim, record=True)
    segs = [seg for seg, _ in segments]
    effort = (task.effort_weight, window_weight(segs))
    one = switched_stepper(gains, plant, task, ctrl, sim, segs)
    first = one or segments[0][1]
    shapes = jax.eval_shape(lambda x: (x.phi[0], x.phi, x.dphi, first.signals(0.0, x)), carry.x)
    recs = grid_recorders(segs, one_loop=one is not None)
    carry = carry._replace(trace=empty_trace(gains, shapes, recs[0].size))
    if one is not None:  # one loop over every segment: XLA compiles the step once
        body, n = make_switched_body(one, segs, sim, dtype, recs[0], torque_statistics)
        carry, _ = scan_segment(body, carry, jnp.arange(n + 1, dtype=jnp.int32))  # + the final sample
    else:
        for i, (seg, stepper) in enumerate(segments):
            final = i == len(segments) - 1  # the last segment's scan ends with the final sample
            body = make_body(stepper, seg, sim, dtype, recs[i], torque_statistics, final)
            carry, _ = scan_segment(body, carry, jnp.arange(seg.n + final, dtype=jnp.int32))
    t, phi, dphi, sigs = records(carry.trace, shapes)
    peak, sumsq = carry.acc
    total = sum(seg.n * seg.h for seg in segs) + segs[-1].h
    return Trace(t, phi, dphi, sigs, peak, rms(sumsq, total)), window_metrics(carry, *effort)


# ctrl and sim are pytrees: their numbers that fix no shape or code path (the nominal model's
# mc_*/cc_*, sim.max_speed) are traced leaves, every other field static metadata
rollout_metrics_jit = jax.jit(rollout_metrics)
rollout_trace_jit = jax.jit(rollout_trace)


def _batched(gains, plant, task, ctrl, sim):
    return jax.vmap(lambda g: rollout_metrics(g, plant, task, ctrl, sim))(gains)


#: vmap over a batch of gains (leading axis on every leaf), one jit-compiled call.
rollout_metrics_batch = jax.jit(_batched)
