r"""The sampled-data closed loop: the controller as it runs on the robot's computer (docs/MODEL.md §7).

With ``controller.rate_hz > 0`` the controller runs every T_s = 1/rate_hz seconds. At each sample
t_k = k T_s, k = 0, 1, …, K − 1 (K = duration/T_s):

1. the sensors read the true joint angles and velocities: the angles rounded to the encoder's step
   2π/encoder_counts (when > 0), then white Gaussian noise added to both (:meth:`SampledLoop.measure`);
2. the controller evaluates eqs. 7–9, 13, 19 and 22 on that reading (the continuous loop's functions,
   :func:`jaxuw.control.laws.nn_do_controller`; or the PD law);
3. the torque is clipped to ±tau_max, delayed by ``delay_samples`` samples and held constant until
   t_{k+1} (zero-order hold);
4. the weights and the observer advance by one forward-Euler step of their laws (eqs. 14, 20) over T_s,
   the observer seeing the applied torque:

   .. math:: \hat W_{k+1} = \hat W_k + T_s \dot{\hat W}(\Theta_k, e_{2,k}, \hat W_k), \qquad
             \hat e_{3,k+1} = \hat e_{3,k} + T_s B M_c^{-1}(τ_k − C_c \dot φ_k − \hat f_{T,k});

5. the plant (arm, water, current) is integrated from t_k to t_{k+1} under the held torque by
   ``sim.integrator`` in ceil(T_s / ``sim.plant_dt``) equal steps.

The metrics use the true state at the sample instants t_0 … t_K (the window's maxima over the t_k in
the window; f̃_T with the plant's acceleration at t_k under the torque applied from t_k), and the
torque statistics the applied, held torque over [0, duration]. One :class:`SampledLoop` serves the
metrics, the trace and the gradient surrogate; it is the sample clock of the one loop of
:mod:`jaxuw.sim.loop` (:meth:`SampledLoop.advance`), which observes the samples as the continuous loop
does. ``vmap`` it at the edge like the continuous loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxuw.config.controller import Controller
from jaxuw.config.params import Plant, Task
from jaxuw.config.sim import SimSettings
from jaxuw.control import controller as C
from jaxuw.control.controller import rbf_centres
from jaxuw.control.laws import (
    Signals,
    controller_rates,
    nn_do_controller,
    nn_do_signals,
    pd_controller,
    pd_signals,
)
from jaxuw.model import plant as P
from jaxuw.model.task import desired_trajectory, prepare
from jaxuw.sim.closed_loop import ClosedLoopState, initial_state
from jaxuw.sim.integrators import INTEGRATORS
from jaxuw.sim.loop import Advance, Body, LoopCarry, initial_carry, scan
from jaxuw.sim.metrics import Recorder, recorders


class SampleGrid(NamedTuple):
    """The sampled loop's grid (host-side, static): K samples of period ``ts``, the first in-window sample
    ``k_window`` (t_k ≥ duration − eval_window), ``substeps`` plant steps per period and the trace's
    stride ``record_every`` (in samples)."""

    ts: float
    n: int
    k_window: int
    substeps: int
    record_every: int


def sample_grid(task: Task, ctrl: Controller, sim: SimSettings) -> SampleGrid:
    """The :class:`SampleGrid` of ``ctrl.rate_hz`` over ``task.duration`` (a whole number of samples:
    :func:`jaxuw.config.validate`)."""
    ts = 1.0 / ctrl.rate_hz
    n = int(round(task.duration * ctrl.rate_hz))
    k_window = max(int(math.ceil((task.duration - task.eval_window) * ctrl.rate_hz - 1e-9)), 0)
    substeps = max(1, int(math.ceil(ts / sim.plant_dt - 1e-9)))
    return SampleGrid(ts, n, k_window, substeps, max(1, int(round(sim.record_every * sim.dt / ts))))


class Sample(NamedTuple):
    """One sample's outcome: the applied torque (held to the next sample), whether each joint's command
    reached its limit, the controller's next state, the delay line, and the Signals at t_k on the
    true state."""

    tau: jnp.ndarray
    at_limit: jnp.ndarray
    ctrl_next: Any
    queue: Any
    signals: Signals


class SampledLoop:
    """The sampled-data closed loop of one instance (module docstring). Everything that does not change
    along the rollout (the task's spline, x(0), the RBF centres, the limits, the noise's key) is set
    up here, once."""

    def __init__(self, gains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings):
        self.gains, self.plant, self.ctrl, self.sim = gains, plant, ctrl, sim
        self.task = task = prepare(task)
        self.x0 = initial_state(gains, plant, task, ctrl)
        self.dtype = dtype = self.x0.phi.dtype
        n = self.x0.phi.shape[0]
        self.centres = None if ctrl.kind == "pd" else jnp.asarray(rbf_centres(ctrl, n), dtype)
        self.grid = sample_grid(task, ctrl, sim)
        tau_max = ctrl.actuators.tau_max
        self.tau_max = None if tau_max is None else jnp.asarray(tau_max, dtype)
        self.key = jax.random.key(ctrl.sensors.seed) if ctrl.sensors.noisy else None
        self.integrate = INTEGRATORS[sim.integrator]

    # ------------------------------------------------------------------ the controller's computer
    def measure(self, k, phi, dphi):
        """The sensors' reading at sample k: angles quantised to 2π/encoder_counts (when > 0), then
        N(0, position_noise²) and N(0, velocity_noise²) noise added, drawn from the key of
        ``sensors.seed`` folded with k (the same seed gives the same sequence whatever the batch)."""
        s = self.ctrl.sensors
        if s.encoder_counts > 0:
            q = 2.0 * math.pi / s.encoder_counts
            phi = q * jnp.round(phi / q)
        if self.key is not None:
            z = jax.random.normal(jax.random.fold_in(self.key, k), (2,) + phi.shape, self.dtype)
            phi, dphi = phi + s.position_noise * z[0], dphi + s.velocity_noise * z[1]
        return phi, dphi

    def clock(self, k):
        """k ↦ (t_k, T_s, method ``None``): t_k = k T_s."""
        return k.astype(self.dtype) * self.grid.ts, self.grid.ts, None

    def sample(self, k, x: ClosedLoopState, queue) -> Sample:
        """Sample k: read, compute the command, limit and delay it, advance the controller's state one
        Euler step, and the Signals at t_k on the true state under the applied torque."""
        gains, ctrl, ts = self.gains, self.ctrl, self.grid.ts
        t = self.clock(k)[0]
        y_phi, y_dphi = self.measure(k, x.phi, x.dphi)
        if ctrl.kind == "pd":
            ref = desired_trajectory(self.task, t)
            command = pd_controller(gains, ref, y_phi, y_dphi)
        else:
            c = nn_do_controller(t, y_phi, y_dphi, x.ctrl, gains, self.task, ctrl, self.centres)
            ref, command = c.ref, c.tau
        if self.tau_max is None:
            limited, at_limit = command, jnp.zeros_like(command)
        else:
            limited = jnp.clip(command, -self.tau_max, self.tau_max)
            at_limit = (jnp.abs(command) >= self.tau_max).astype(self.dtype)
        if queue is None:
            tau = limited
        else:  # the oldest command goes out, the new one joins the line
            tau, queue = queue[0], jnp.concatenate([queue[1:], limited[None]])
        arm = P.arm_in_water(self.plant, t, x.phi, x.dphi, tau)  # the true state under the applied τ
        if ctrl.kind == "pd":
            return Sample(tau, at_limit, None, queue, pd_signals(ref, x.phi, tau, arm))
        rates = controller_rates(gains, c, x.ctrl, tau, y_dphi)
        ctrl_next = jax.tree_util.tree_map(lambda s, r: s + ts * r, x.ctrl, rates)
        if ctrl.weight_bound is not None:  # bounded adaptation: each row back onto its ball
            ctrl_next = ctrl_next._replace(W=C.project_weights(ctrl_next.W, ctrl.weight_bound))
        err = C.tracking_errors(gains, ref, x.phi, x.dphi)  # of the true state
        return Sample(tau, at_limit, ctrl_next, queue, nn_do_signals(ctrl, c, err, tau, x.dphi, arm))

    # ------------------------------------------------------------------ the plant between samples
    def plant_rate(self, tau):
        """(φ, φ̇) ↦ (φ̇, φ̈) of the arm in the water under the held torque τ (eq. 4)."""
        plant = self.plant

        def f(t, s):
            phi, dphi = s
            return (dphi, P.arm_in_water(plant, t, phi, dphi, tau).ddphi), None

        return f

    def hold(self, k, phi, dphi, tau):
        """The plant from t_k to t_{k+1} under τ: ``substeps`` steps of ``sim.integrator``."""
        f, g = self.plant_rate(tau), self.grid
        h = g.ts / g.substeps
        t0 = self.clock(k)[0]
        s = (phi, dphi)
        for i in range(g.substeps):
            s, _ = self.integrate(f, t0 + i * h, s, h)
        return s

    # ------------------------------------------------------------------ the loop
    def advance(self, carry: LoopCarry, k, t, h, method) -> Advance:
        """The sample clock's advance (:class:`~jaxuw.sim.loop.Body`): sample k, then the plant to
        t_{k+1} under the applied torque."""
        s = self.sample(k, carry.x, carry.queue)
        phi, dphi = self.hold(k, carry.x.phi, carry.x.dphi, s.signals.tau)
        return Advance(ClosedLoopState(phi, dphi, s.ctrl_next), s.signals, s.at_limit, queue=s.queue)

    def carry(self, acc_like: int = 0, run: bool = False, objectives: bool = False) -> LoopCarry:
        """The carry at t = 0 with an empty delay line (``delay_samples`` zero torques), with the run's
        torque statistics and the count at the limit if ``run`` (trace mode), and the objective terms'
        sums if ``objectives`` or ``task.terms``."""
        d, n = self.ctrl.delay_samples, self.x0.phi.shape[0]
        queue = jnp.zeros((d, n), self.dtype) if d > 0 else None
        effort, sums = self.task.effort_weight > 0, objectives or bool(self.task.terms)
        return initial_carry(self.gains, self.x0, self.sim.max_speed, acc_like, effort, run, run, queue, sums)

    @property
    def sum_scale(self) -> float:
        """Each sample counts 1 in the tracking integrals' sums: Δt = T_s after the sum."""
        return self.grid.ts

    def body(self, reduce: Callable | None = None, record: Recorder | None = None) -> Body:
        """The scan body over sample numbers k = 0 … K: one sample, what it is observed for, the plant
        to t_{k+1}. ``reduce(acc, signals, in_window, T_s)`` folds each sample into the carry's
        accumulator; ``record`` (a :class:`~jaxuw.sim.metrics.Recorder`) writes (t_k, φ, φ̇, Signals)
        to the carry's buffer. The final sample t_K = duration counts in the window's maxima, the
        reducer and the records, but its torque is never applied (not in the effort and torque
        statistics)."""
        g = self.grid
        return Body(
            self.advance,
            self.clock,
            g.k_window,
            self.sim.max_speed,
            record,
            reduce,
            k_final=g.n,
            final_applied=False,
            weighted=False,
        )

    @property
    def window_weight(self) -> int:
        """The window's applied samples (the final one's torque is not): the effort RMS's count."""
        return max(self.grid.n - self.grid.k_window, 1)

    @property
    def run_weight(self) -> int:
        """The run's applied samples: the torque statistics' count."""
        return self.grid.n

    @property
    def window_samples(self) -> int:
        """The window's samples, the final one included."""
        return self.grid.n - self.grid.k_window + 1

    @property
    def recorders(self) -> list:
        """Trace mode's recorder: every ``grid.record_every``-th sample (in whole strides) and t = duration."""
        return recorders([(0, self.grid.n, self.grid.record_every)], one_loop=True)

    def sample_shapes(self, carry: LoopCarry):
        """The shapes of one record (t, φ, φ̇, Signals)."""
        k0 = jnp.asarray(0, jnp.int32)
        return jax.eval_shape(
            lambda c: (c.x.phi[0], c.x.phi, c.x.dphi, self.sample(k0, c.x, c.queue).signals), carry
        )

    def scan(self, carry: LoopCarry, record: bool = False, reduce=None, checkpoint: bool = False):
        """``carry`` after the whole loop, k = 0 … K, in one ``lax.scan`` (``record``: into its trace
        buffer; ``reduce``: the accumulator's reducer; ``checkpoint``: reverse mode stores only the
        carry per sample)."""
        body = self.body(reduce, self.recorders[0] if record else None)
        return scan(body, carry, jnp.arange(self.grid.n + 1, dtype=jnp.int32), checkpoint)[0]
