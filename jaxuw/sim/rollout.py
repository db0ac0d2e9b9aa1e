"""The continuous clock: fixed-step integration of the closed loop on the step-size policy's grid
(docs/MODEL.md §4), rolled out by the one loop of :mod:`jaxuw.sim.loop`, and the fitness (eq. 40).

Two single-instance modes, both pure and jit-able (``ctrl`` and ``sim`` static):

* :func:`rollout_metrics` carries running maxima over the evaluation window and stores no trajectory:
  memory is O(1) in the duration. This is what the GA evaluates, ``vmap``-ed over a population.
* :func:`rollout_trace` records a sample every ``sim.record_every·sim.dt`` seconds for plots.

Samples are taken at the grid times t_k of :func:`time_grid`'s segments (the final state included); a
sample is in the evaluation window when t_k ≥ duration − eval_window. The signals at t_k come from the
first integrator stage, so they cost nothing extra. The loop's advance is :class:`Integrate`, one step
of a fused (:mod:`jaxuw.sim.kernel`) or a generic Runge–Kutta stepper; the final sample (t = duration)
is the loop's last iteration, whose step is not used, and trace mode writes its records into buffers
the loop carries (:class:`~jaxuw.sim.metrics.Recorder`), so that a program holds one copy of the step.
A sampled controller (``controller.rate_hz > 0``) runs the sample clock, :mod:`jaxuw.sim.sampled`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxuw.config.controller import Controller
from jaxuw.config.params import Plant, Task
from jaxuw.config.sim import SimSettings
from jaxuw.control.controller import rbf_centres
from jaxuw.model.task import prepare
from jaxuw.sim import kernel, sampled
from jaxuw.sim.closed_loop import AnyGains, closed_loop_derivative, initial_state
from jaxuw.sim.integrators import GenericStepper
from jaxuw.sim.loop import Advance, Body, LoopCarry, initial_carry, scan, trace_of, window_metrics
from jaxuw.sim.metrics import Metrics, Recorder, empty_trace, recorders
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
    """(steps, first in-window step) of the uniform grid of ``sim.dt``."""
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


class Integrate:
    """The continuous clock's advance (:class:`~jaxuw.sim.loop.Body`): one step of ``stepper`` from
    (t_k, x) over h. A stepper with a time table gets its time functions from the carry, computed at
    the end of the step before: a value that crosses the loop boundary is stored once, where one
    computed inside the step would be recomputed by XLA in every fusion that reads it. The values are
    the same."""

    def __init__(self, stepper, clock: Callable):
        self.stepper, self.clock = stepper, clock

    def table(self, k):
        """The time table of step k (``None`` for a stepper without one)."""
        return self.stepper.time_table(*self.clock(k)) if self.stepper.has_time_table else None

    def start(self, carry: LoopCarry, k) -> LoopCarry:
        return carry._replace(table=self.table(k))

    def __call__(self, carry: LoopCarry, k, t, h, method) -> Advance:
        x_new, sig = self.stepper.step(t, carry.x, h, carry.table, method)
        return Advance(x_new, sig, table=self.table(k + 1))


def make_body(
    stepper,
    seg: Segment,
    sim: SimSettings,
    dtype,
    record: Recorder | None = None,
    reduce: Callable | None = None,
    final: bool = False,
) -> Body:
    """The :class:`~jaxuw.sim.loop.Body` of one segment (its clock, its window); ``final``: the segment
    ends at t = duration and its scan runs ``seg.n + 1`` iterations, the last the final sample."""
    last = seg.n if final else seg.n - 1  # the last iteration's step number
    clock = segment_clock(seg, dtype)
    return Body(
        Integrate(stepper, clock),
        clock,
        seg.k_window if seg.k_window <= last else None,
        sim.max_speed,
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
    """The :class:`~jaxuw.sim.loop.Body` of the whole multirate grid as one loop (a switched
    ``stepper``): the window maxima are those of the last segment's in-window steps and the final
    sample (the others have none: checked); ``record``: trace mode's one-loop recorder
    (:func:`grid_recorders`). The values of one loop per segment within rounding (tested to 1e-9).
    Returns (body, total steps n): scan the step numbers 0 … n, the last the final sample."""
    if any(seg.k_window < seg.n for seg in segments[:-1]):
        raise ValueError("make_switched_body: only the last segment may hold window samples")
    clock, n, starts = switched_clock(segments, dtype)
    k_window = starts[-2] + min(segments[-1].k_window, segments[-1].n)
    return Body(Integrate(stepper, clock), clock, k_window, sim.max_speed, record, reduce, k_final=n), n


def grid_recorders(segments, one_loop: bool) -> list:
    """Trace mode's recorders (:func:`~jaxuw.sim.metrics.recorders`) of ``segments``: one for the one
    loop over all of them, or one per segment's loop."""
    return recorders([(seg.k0, seg.n, seg.record_every) for seg in segments], one_loop)


def window_weight(segments) -> float:
    """Σ h over the evaluation window's samples (the last segment's window steps and the final sample):
    the denominator of the effort term's time-weighted RMS."""
    last = segments[-1]
    return (max(last.n - last.k_window, 0) + 1) * last.h


class Grid:
    """The continuous clock of a rollout: the segments of :func:`time_grid` (``uniform``: the uniform grid
    of ``sim.dt`` whatever ``sim.policy`` says, the gradient surrogate's), each with its stepper, x(0),
    and the one loop over them (one scan with a switched stepper where :func:`switched_stepper`
    applies, else one per segment). Its interface is the sample clock's
    (:class:`~jaxuw.sim.sampled.SampledLoop`), so that a rollout is written once for both
    (:func:`clock`): ``carry``, ``sample_shapes``, ``recorders``, ``scan`` and the weights of its
    sums: ``window_weight`` (Σ h over the window's samples: the effort RMS's denominator),
    ``run_weight`` (over the run's) and ``window_samples`` (the window's samples, the final one
    included)."""

    def __init__(self, gains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings, uniform=False):
        if uniform:
            sim = dataclasses.replace(sim, policy="uniform")
        self.gains, self.task, self.sim = gains, task, sim
        self.segments = time_grid(task, sim)
        steppers = {}
        for seg in self.segments:
            if seg.integrator not in steppers:
                steppers[seg.integrator], x0 = step_and_initial_state(
                    gains, plant, task, ctrl, sim, seg.integrator
                )
        self.steppers = [steppers[seg.integrator] for seg in self.segments]
        self.x0, self.dtype = x0, x0.phi.dtype
        self.one = switched_stepper(gains, plant, task, ctrl, sim, self.segments)
        self.recorders = grid_recorders(self.segments, one_loop=self.one is not None)
        last = self.segments[-1]
        self.window_weight = window_weight(self.segments)
        self.run_weight = sum(seg.n * seg.h for seg in self.segments) + last.h
        self.window_samples = max(last.n - last.k_window, 0) + 1

    #: the tracking integrals' sums are weighted by each step h: no scale after the sum
    sum_scale = 1.0

    def carry(self, acc_like: int = 0, run: bool = False, objectives: bool = False) -> LoopCarry:
        """The carry at t = 0 (:func:`~jaxuw.sim.loop.initial_carry`), with the run's torque statistics
        if ``run`` (trace mode) and the objective terms' sums if ``objectives`` or ``task.terms``."""
        effort = self.task.effort_weight > 0
        sums = objectives or bool(self.task.terms)
        return initial_carry(self.gains, self.x0, self.sim.max_speed, acc_like, effort, run, sums=sums)

    def sample_shapes(self, carry: LoopCarry):
        """The shapes of one record (t, φ, φ̇, Signals)."""
        first = self.one or self.steppers[0]
        return jax.eval_shape(lambda x: (x.phi[0], x.phi, x.dphi, first.signals(0.0, x)), carry.x)

    def scan(self, carry: LoopCarry, record: bool = False, reduce=None, checkpoint: bool = False):
        """``carry`` after every step and the final sample (``record``: into its trace buffer;
        ``reduce``: the accumulator's reducer; ``checkpoint``: reverse mode stores only the carry)."""
        recs = self.recorders if record else None
        if self.one is not None:  # one loop over every segment: XLA compiles the step once
            body, n = make_switched_body(
                self.one, self.segments, self.sim, self.dtype, recs and recs[0], reduce
            )
            return scan(body, carry, jnp.arange(n + 1, dtype=jnp.int32), checkpoint)[0]
        for i, (seg, stepper) in enumerate(zip(self.segments, self.steppers)):
            final = i == len(self.segments) - 1  # the last segment's scan ends with the final sample
            body = make_body(stepper, seg, self.sim, self.dtype, recs and recs[i], reduce, final)
            carry, _ = scan(body, carry, jnp.arange(seg.n + final, dtype=jnp.int32), checkpoint)
        return carry


def clock(gains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings, uniform: bool = False):
    """The clock a rollout of ``ctrl`` runs on: the sample clock for a sampled controller
    (``controller.rate_hz > 0``, :class:`~jaxuw.sim.sampled.SampledLoop`), else the continuous grid
    (:class:`Grid`; ``uniform``: of ``sim.dt``)."""
    if ctrl.sampled:
        return sampled.SampledLoop(gains, plant, task, ctrl, sim)
    return Grid(gains, plant, task, ctrl, sim, uniform)


def rollout_metrics(
    gains: AnyGains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings, objectives: bool = False
) -> Metrics:
    """Integrate 0 → duration on the rollout's clock (:func:`time_grid`, or the sample clock of a
    sampled controller: :mod:`jaxuw.sim.sampled`) and return the window maxima, fitness (eq. 40, or
    ``[fitness] terms``) and ``diverged``; with ``objectives`` (or ``task.terms``) also every
    objective term (:class:`~jaxuw.sim.metrics.Objectives`).

    ``diverged`` is set when any state is non-finite or |φ̇| exceeds ``sim.max_speed`` at any step
    (it is sticky), or when a metric is non-finite.
    """
    c = clock(gains, plant, task, ctrl, sim)
    return window_metrics(c.scan(c.carry(objectives=objectives)), task, c.window_weight, c.sum_scale)


def rollout_trace(gains: AnyGains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings):
    """Integrate and record (t, φ, φ̇, Signals) at the grid times whose index on their segment's grid is
    a multiple of its ``record_every`` (about every ``sim.record_every·dt`` seconds, on the uniform
    run's sample times where the segment's step divides that interval), and at the end
    (:func:`grid_recorders`; a sampled controller: every ``record_every·dt / T_s``-th sample).

    Returns ``(Trace, Metrics)``; the metrics, every objective term with them, are computed from every
    step, exactly as in :func:`rollout_metrics` (the same loop, with records), not from the recorded
    samples. ``tau_rms``
    is the time-weighted RMS over every grid time (a sampled controller: over the applied, held
    torque; ``tau_at_limit`` counts its samples whose command reached the limit).
    """
    c = clock(gains, plant, task, ctrl, sim)
    carry = c.carry(run=True, objectives=True)
    shapes = c.sample_shapes(carry)
    carry = c.scan(carry._replace(trace=empty_trace(gains, shapes, c.recorders[0].size)), record=True)
    metrics = window_metrics(carry, task, c.window_weight, c.sum_scale)
    return trace_of(carry, shapes, c.run_weight), metrics


# ctrl and sim are pytrees: their numbers that fix no shape or code path (the nominal model's
# mc_*/cc_*, sim.max_speed) are traced leaves, every other field static metadata
rollout_metrics_jit = jax.jit(rollout_metrics, static_argnames="objectives")
rollout_trace_jit = jax.jit(rollout_trace)
