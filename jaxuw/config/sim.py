"""The numerical simulation's settings (config section ``[sim]``, docs/guide/accuracy.md)."""

from __future__ import annotations

import dataclasses

from jaxuw.config.schema import NOT_IN_THE_STEP, param, register

#: The integration methods (``sim.integrator`` and the multirate grid's two methods), and those with a
#: Runge–Kutta tableau, which the fused step runs (:data:`jaxuw.sim.tableau.TABLEAUX`).
METHODS = ("rk4", "dp5", "srk4", "qsrk5", "heun", "euler")
TABLEAU_METHODS = ("rk4", "dp5", "srk4", "qsrk5")


@register
@dataclasses.dataclass(frozen=True)
class SimSettings:
    """Settings of the numerical simulation (docs/guide/accuracy.md); a pytree whose one
    leaf is ``max_speed`` (traced), every other field static (it fixes shapes or code paths). How a
    batch is spread over the machine is :class:`jaxuw.config.settings.EvaluatorSettings`, apart.

    dt            the reference step (s): the step of the ``uniform`` policy, of the stability fallback,
                  of ``--conditioning`` and of the gradient surrogate, with ``integrator``. Default 0.1 ms
                  [decision]: RK4 at 0.1 ms puts every sampled chromosome of the GA box within 1e-3 of
                  its dt/4 fitness (``tests/test_accuracy.py``). 0.5 ms integrates the whole box
                  *stably*, but the DO error f̃_T (which contains the closed-loop acceleration,
                  amplified by K1 and K2) is off by up to 40× at the all-511 corner there.
    integrator    the method at ``dt``: ``"rk4"`` (classical, default), ``"dp5"`` (Dormand–Prince,
                  5th order, 6 stages, fixed step), ``"srk4"`` (order 4, 7 stages, stable to hλ = −14.5
                  on the real axis: :data:`jaxuw.sim.tableau.SRK4`), ``"qsrk5"`` (order 5, 7 stages,
                  follows a stiff mode's moving equilibrium like an exact step for hλ ∈ [−2.15, 0]:
                  :data:`jaxuw.sim.tableau.QSRK5`), ``"heun"`` or ``"euler"``.
    policy        ``"multirate"`` (default) or ``"uniform"``. The state itself is accurate at 0.5 ms (RK4);
                  only f̃_T, which the fitness samples inside the evaluation window, needs a fine step.
                  ``multirate`` integrates with ``coarse_integrator`` at ``coarse_dt`` up to
                  ``switch_margin`` seconds before the window and with ``window_integrator`` at
                  ``window_dt`` from there to the end (60-s paper run: 19 200 SRK4 steps at 2.5 ms and
                  24 000 QSRK5 steps at 0.5 ms, instead of 600 000 RK4 steps; a fixed sample agrees with
                  uniform RK4 at dt/4 within 1e-3, tested on a 20-s scenario and over 60 s by
                  ``scripts/accuracy_guard.py``). A member that diverges under ``multirate`` is
                  re-simulated under ``uniform`` (stability fallback). ``uniform`` integrates with
                  ``integrator`` at ``dt`` everywhere: the reference the accuracy guard uses.
    window_dt     the multirate step from ``switch_margin`` before the window to the end (s). Default
                  0.5 ms with ``window_integrator = "qsrk5"`` [decision]:
                  inside the window f̃_T reads the observer's stiff mode, and what limits the step is
                  how well the method follows that mode's moving equilibrium (docs/MODEL.md §4.2), not
                  its order. Over the guard's sample (60-s scenario) QSRK5 at 0.5 ms stays within 6.0e-4
                  of the dt/4 reference apart from random-0's coarse-step error (DP5 at 0.25 ms: 1.6e-4;
                  DP5 at 0.4 ms errs 0.23 on the 20-s scenario), in half the steps of DP5 at 0.25 ms,
                  each ≈ 1.1–1.3 DP5 steps; ``window_integrator = "dp5"`` with ``window_dt = 2.5e-4`` is
                  the accurate alternative.
    window_integrator  the method at ``window_dt`` (``"qsrk5"``; same choices as ``integrator``).
    coarse_dt     the multirate step before the margin (s); the step used is the largest whole multiple
                  of ``window_dt`` not above it (with ``window_dt`` > ``coarse_dt/2``: ``window_dt``
                  throughout). Default 2.5 ms with ``coarse_integrator = "srk4"`` [decision]: before the
                  window the step is limited by stability, and SRK4's bound at the GA box's stiffest
                  corner (|λ| ≈ 5500 s⁻¹ at K2 = B = 511) is 2.65 ms, RK4's 0.508 ms. 5× fewer steps
                  than RK4 at 0.5 ms, each ≈ 2.4 RK4 steps (the accuracy guard finds 2.5 ms as accurate as
                  2 ms); a stability fallback covers members that are stiffer still.
    coarse_integrator  the method at ``coarse_dt`` (``"srk4"``; ``"rk4"`` needs ``coarse_dt = 5e-4`` for
                  stability).
    switch_margin seconds of window steps before the window (2 s): the errors of the coarse steps must
                  decay before the window; with 0.1–1 s the default GA's best gains are 2e-2 to 1800×
                  off on a 20-s scenario (docs/guide/accuracy.md), with 2 s 7e-8.
    one_loop      under ``multirate``, integrate every segment in one ``lax.scan`` whose fused step
                  switches tableau per step (:func:`jaxuw.sim.rollout.make_switched_body`), so that XLA
                  compiles the 7-stage step once instead of once per segment [decision: on by default,
                  it takes a GA program's compilation from ≈ 9–12 s to ≈ 6 s at the same run time and
                  fitness within rounding, docs/performance.md]; ``false``: one
                  loop per segment. Metrics and trace mode alike.
    kernel        ``"auto"`` (default): the fused step of :mod:`jaxuw.sim.kernel` where it applies (two
                  links, closed-form model, lumped drag, diagonal centres, NN-DO, a method with a tableau), else the
                  generic step; ``"generic"``: always the integrator of :mod:`jaxuw.sim.rollout` on
                  :func:`~jaxuw.sim.closed_loop.closed_loop_derivative`. Equal up to rounding (tested).
    stage_values  how the fused step has XLA evaluate each stage's scalar values: ``"stored"`` (default)
                  computes each once and stores it, ``"recomputed"`` lets XLA copy it into every fusion
                  that reads it (:class:`jaxuw.sim.kernel.FusedStepper`). The formulas are the same;
                  the rounding differs in the last bits, so this is a setting of the numbers, not of the
                  machine: a process with or without the CLI's XLA options computes the same bits for
                  the same value. ``"stored"`` is the fast form under the CLI's one kernel per loop
                  (:mod:`jaxuw.run.xla_setup`); under XLA's per-fusion dispatch ``"recomputed"`` is.
    precision     ``"float64"`` (default; float32 is off by several % in the last-10-s error).
    max_speed     divergence bound on |φ̇| (rad/s). The desired speeds are ≤ 1.5 rad/s; a stable
                  closed loop stays far below 50 rad/s, so a larger speed means the run has blown
                  up (numerically or physically) and it is flagged ``diverged``.
    record_every  in trace mode, keep one sample every ``record_every·dt`` seconds (on a grid of step h:
                  every round(record_every·dt/h) steps; in the sampled loop every round(record_every·dt/T_s)
                  samples).
    plant_dt      the sampled loop's largest step of the plant between two samples (s): each control
                  period T_s is integrated by ``integrator`` in ceil(T_s/plant_dt) equal steps with the held
                  torque. Default 1 ms [decision: with the observer discrete, the plant alone is not stiff;
                  docs/MODEL.md §7 gives the measured convergence]. Ignored by the continuous loop.
    """

    dt: float = param(
        1e-4,
        unit="s",
        doc="the reference step: the `uniform` policy's, the stability fallback's and the gradient surrogate's",
        check=lambda v: v > 0,
        allowed="> 0 s",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    integrator: str = param(
        "rk4",
        doc="the method at `dt`: `rk4`, `dp5`, `srk4`, `qsrk5`, `heun` or `euler`",
        choices=METHODS,
        static=True,
        fused=TABLEAU_METHODS,
    )
    policy: str = param(
        "multirate",
        doc="`multirate` (coarse steps, then fine steps over the window) or `uniform` (`integrator` at `dt`)",
        choices=("multirate", "uniform"),
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    window_dt: float = param(
        5e-4,
        unit="s",
        doc="multirate step from `switch_margin` before the window to the end",
        check=lambda v: v > 0,
        allowed="> 0 s",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    window_integrator: str = param(
        "qsrk5", doc="the method at `window_dt`", choices=METHODS, static=True, fused=NOT_IN_THE_STEP
    )
    coarse_dt: float = param(
        2.5e-3,
        unit="s",
        doc="multirate step before that (a whole multiple of `window_dt` is used)",
        check=lambda v: v > 0,
        allowed="> 0 s",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    coarse_integrator: str = param(
        "srk4", doc="the method at `coarse_dt`", choices=METHODS, static=True, fused=NOT_IN_THE_STEP
    )
    switch_margin: float = param(
        2.0,
        unit="s",
        doc="time of fine steps before the evaluation window",
        check=lambda v: v >= 0,
        allowed=">= 0 s",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    one_loop: bool = param(
        True,
        doc="the multirate segments in one loop with a switched step (one compiled step)",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    kernel: str = param(
        "auto",
        doc="`auto`: the fused 2-link kernel where it applies; `generic`: never",
        choices=("auto", "generic"),
        static=True,
        fused=("auto",),
    )
    stage_values: str = param(
        "stored",
        doc="`stored` or `recomputed`: whether the fused step keeps each stage's values",
        choices=("stored", "recomputed"),
        static=True,
    )
    precision: str = param(
        "float64", doc="`float64` or `float32`", choices=("float64", "float32"), static=True
    )
    max_speed: float = param(
        50.0,
        unit="rad/s",
        doc="divergence bound on \\|φ̇\\|: beyond it the run is marked diverged (fitness +inf)",
        check=lambda v: v > 0,
        allowed="> 0 rad/s",
        fused=NOT_IN_THE_STEP,
    )
    record_every: int = param(
        100,
        unit="steps",
        doc="trace sampling: one sample every record_every · dt seconds",
        check=lambda v: v >= 1,
        allowed="an integer >= 1",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    plant_dt: float = param(
        1e-3,
        unit="s",
        doc="digital loop: the plant's RK4 step between samples (ceil(T_s / plant_dt) steps per sample)",
        check=lambda v: v > 0,
        allowed="> 0 s",
        static=True,
        fused=NOT_IN_THE_STEP,
    )

    def describe(self) -> str:
        """One line naming the grid, e.g. ``multirate: srk4 at 0.0025 s, qsrk5 at 0.0005 s from 2 s
        before the window``."""
        if self.policy == "uniform":
            return f"uniform: {self.integrator} at {self.dt:g} s"
        return (
            f"multirate: {self.coarse_integrator} at {self.coarse_dt:g} s, {self.window_integrator} at "
            f"{self.window_dt:g} s from {self.switch_margin:g} s before the window"
        )

    def program_key(self, trace: bool = False) -> SimSettings:
        """These settings with ``record_every`` set to its default unless ``trace`` (it does not change a
        metrics rollout's traced program): what to pass as a static ``jit`` argument."""
        return dataclasses.replace(self, record_every=self.record_every if trace else 100)
