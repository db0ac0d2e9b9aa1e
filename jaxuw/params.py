"""Parameter types: the plant, the task, the controller, the gains and the simulation settings.

Following brax / gymnax, the *model* (what does not change during a rollout) is kept apart from the
*state* that the scan carries (:mod:`jaxuw.sim.closed_loop`):

* :class:`Plant` (with its :class:`Current`) and the trajectory part of :class:`Task` are pytrees
  whose leaves are numbers or arrays, so a batch of plants or tasks can be ``vmap``-ed over.
* :class:`Gains` and :class:`PDGains` are ``NamedTuple`` pytrees: the GA's population is a
  :class:`Gains` whose leaves have a leading batch axis.
* :class:`Controller` and :class:`SimSettings` are frozen, hashable dataclasses whose fields fix
  shapes and code paths (number of RBF nodes, centre layout, integrator, dt, number of steps): those
  are static (``jit``'s meta fields). A few numbers that change neither are traced leaves instead
  (the nominal model's ``mc_*``/``cc_*``, the torque limits ``tau_max``, the sensors' seed,
  ``max_speed``), so a new value reuses the compiled rollout and a batch of them can be
  ``vmap``-ed over.

The tuners' own settings (the GA, per-gain ranges, the population evaluator) are :mod:`jaxuw.settings`.
Every default is the one of docs/MODEL.md (section numbers below are that document's).
Values are validated once, on the host, by :func:`jaxuw.config.validate` before anything is traced.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import numpy as np

Vec = tuple[float, ...]


def gain_names(n_links: int = 2) -> tuple[str, ...]:
    """The tuned gains' names in chromosome order (docs/MODEL.md §5): K1, K2, psi, gamma1 …
    gamma_n, mu, B; the one definition of that order (:meth:`Gains.as_vector`, the GA's genes)."""
    return ("K1", "K2", "psi", *(f"gamma{j}" for j in range(1, n_links + 1)), "mu", "B")


#: Names of the seven tuned gains of the 2-link arm, in chromosome order (docs/MODEL.md §5).
GAIN_NAMES = gain_names(2)


def _register(cls, meta=()):
    data = [f.name for f in dataclasses.fields(cls) if f.name not in meta]
    return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=list(meta))


@dataclasses.dataclass(frozen=True)
class Current:
    """Water current v_w(t) (docs/MODEL.md §1, paper Fig. 5).

    .. math:: |v_w|(t) = b + s / (1 + e^{k (t_s - t)}) + a \\sin(\\omega t),\\quad
              v_w = |v_w| (\\cos\\theta, \\sin\\theta)

    Defaults give the paper's smooth step from 0.5 to 1.5 m/s near t = 34 s along +x.
    ``oscillation_amplitude``/``oscillation_frequency`` (m/s, rad/s) add an optional wave component
    (0 by default: not in the paper).
    """

    base: float = 0.5  # b, m/s
    step: float = 1.0  # s, m/s
    step_time: float = 34.0  # t_s, s
    steepness: float = 5.0  # k, 1/s
    direction: float = 0.0  # theta, rad from +x
    oscillation_amplitude: float = 0.0  # a, m/s
    oscillation_frequency: float = 0.0  # omega, rad/s


@dataclasses.dataclass(frozen=True)
class Plant:
    """The planar 2-link underwater manipulator (docs/MODEL.md §1, paper §5 and Table 1).

    Links are solid cylinders of radius R and length l; centre of mass at l/2. The water adds mass
    m_a = C_a ρ V and buoyancy b = ρ V with V = π R² l (eqs. 1, 29; C_a = ``ca`` = 1, the paper's
    m_a = ρV, is the potential-flow value of a cylinder in cross-flow). Drag is Morison's quadratic
    law with coefficient C_d:

    * ``drag_model = "lumped"`` (default, docs/MODEL.md §1): on the projected area 2 R l at each link's
      centre, with the full relative velocity of the centre;
    * ``drag_model = "strip"`` (higher fidelity, not in the paper): strip theory with the cross-flow
      principle — per unit length ½ ρ C_d 2R |u_n| u_n on the velocity component u_n normal to the
      link, integrated along each link by Gauss–Legendre quadrature with ``strip_points`` nodes.

    Three options cover what the paper leaves open (docs/MODEL.md §1; studied by
    ``scripts/calibrate_paper.py``): ``inertia_factor`` (link inertia about its centre
    I_c,i = inertia_factor · m_i l_i²; eq. 30 as printed implies ¼, a slender rod has 1/12),
    ``net_weight`` (gravity acts on w_i = m_r,i − net_weight · ρV_i: 0 is the dry weight of the
    printed G's consistent form, 1 the net weight with the buoyancy fully acting) and ``drag_area``
    (lumped drag on A_i = 2 R_i l_i, ``"projected"``, or π R_i², ``"disc"``; static).

    ``rho = 0`` gives the same arm in air (no added mass, buoyancy or drag). ``drag_model`` and
    ``strip_points`` are static (they choose the code path and shapes).

    Any number of links n ≥ 2 (one entry per link in ``m_dry``, ``length``, ``radius``): ``model =
    "auto"`` uses the closed form of eqs. 30–31 for two links and the generic model of
    :mod:`jaxuw.model.nlink` (M from the kinetic energy, C from Christoffel symbols) otherwise.
    """

    m_dry: Vec = (2.0, 0.85)  # kg
    length: Vec = (0.35, 0.31)  # m
    radius: Vec = (0.1, 0.1)  # m
    rho: float = 1000.0  # kg/m^3  [decision: not stated in the paper]
    g: float = 9.81  # m/s^2
    cd: float = 0.82  # drag coefficient
    current: Current = dataclasses.field(default_factory=Current)
    ca: float = 1.0  # added-mass coefficient C_a
    inertia_factor: float = 0.25  # link inertia about its centre I_c = inertia_factor·m·l² (eq. 30: ¼)
    net_weight: float = 0.0  # gravity acts on m_dry − net_weight·ρV: 0 dry weight (default), 1 net weight
    drag_area: str = "projected"  # lumped drag's area: "projected" 2Rl (default) or "disc" πR² (static)
    drag_model: str = "lumped"  # "lumped" or "strip" (static)
    strip_points: int = 8  # Gauss–Legendre nodes per link for "strip" (static)
    model: str = "auto"  # "auto", "closed-form" (2 links) or "generic" (n links, jaxuw.model.nlink) (static)

    @property
    def n_links(self) -> int:
        return len(self.m_dry) if isinstance(self.m_dry, (tuple, list)) else int(self.m_dry.shape[-1])


@dataclasses.dataclass(frozen=True)
class Task:
    """The tracking task (docs/MODEL.md §2).

    Desired trajectory φ_d,j(t) = offset_j + amplitude_j · sin(frequency_j · t + phase_j); the
    defaults give the paper's φ_d = (3 sin 0.5t, 3 cos 0.5t). ``phi0 = None`` starts on the
    trajectory, φ(0) = φ_d(0) [decision]; ``dphi0`` is φ̇(0) (0 by default, [decision]).

    ``duration`` and ``eval_window`` (seconds) are static: they fix the number of steps. The fitness
    and the reported maxima are taken over t ∈ [duration − eval_window, duration]. ``effort_weight``
    (config section ``[fitness]``, N·m⁻¹, static, 0 by default) adds the control effort to eq. 40:
    F = eq. 40 + effort_weight · Σ_j RMS(τ_j over the window) (docs/MODEL.md §7).

    ``trajectory = "waypoints"``: φ_d is the C² cubic spline through (``waypoint_t``, ``waypoint_phi``),
    clamped (zero velocity at the first and last waypoint), with exact φ̇_d, φ̈_d from the spline; it
    holds the last waypoint after the last time (docs/MODEL.md §2). In a TOML file,
    ``waypoints = "path.csv"`` (columns t, phi1 … phin; relative to the TOML file) fills both fields
    and, unless ``duration`` is given, sets it to the last waypoint's time.
    """

    amplitude: Vec = (3.0, 3.0)  # rad
    frequency: Vec = (0.5, 0.5)  # rad/s
    phase: Vec = (0.0, math.pi / 2)  # rad
    offset: Vec = (0.0, 0.0)  # rad
    phi0: Vec | None = None  # rad; None: φ_d(0)
    dphi0: Vec = (0.0, 0.0)  # rad/s
    duration: float = 60.0  # s (static)
    eval_window: float = 10.0  # s (static)
    trajectory: str = "sine"  # "sine" (the paper's) or "waypoints" (static)
    waypoint_t: Vec | None = None  # s, strictly increasing (trajectory = "waypoints")
    waypoint_phi: tuple[Vec, ...] | None = None  # rad, one row per waypoint time, one column per joint
    spline: object | None = None  # derived: the spline's second derivatives (jaxuw.model.task.prepare)
    effort_weight: float = (
        0.0  # config [fitness]: adds effort_weight · Σ_j RMS_window(τ_j) to eq. 40 (static)
    )


@dataclasses.dataclass(frozen=True)
class Actuators:
    """The joint actuators' limits (config section ``[actuators]``, docs/MODEL.md §7).

    tau_max   per-joint torque limit (N·m), one entry per joint; the controller's torque is clipped to
              ±tau_max before the plant and the disturbance observer see it. ``None`` (default):
              unlimited. Needs the sampled loop (``controller.rate_hz > 0``).
    """

    tau_max: Vec | None = None


@dataclasses.dataclass(frozen=True)
class Sensors:
    """The joint sensors of the sampled loop (config section ``[sensors]``, docs/MODEL.md §7).

    position_noise  standard deviation (rad) of the white Gaussian noise added to each sampled joint
                    angle (after the encoder's quantisation).
    velocity_noise  standard deviation (rad/s) of the white Gaussian noise added to each sampled joint
                    velocity.
    encoder_counts  counts per revolution; > 0 rounds each sampled angle to a multiple of
                    2π/encoder_counts; 0 (default): no quantisation.
    seed            the noise's seed: the same seed gives the same noise sequence, bit for bit.

    The noise levels and the counts are static (zero noise compiles no random numbers); the seed is a
    traced leaf, so a batch of seeds can be ``vmap``-ed over.
    """

    position_noise: float = 0.0
    velocity_noise: float = 0.0
    encoder_counts: int = 0
    seed: int = 0

    @property
    def noisy(self) -> bool:
        return self.position_noise > 0 or self.velocity_noise > 0


@dataclasses.dataclass(frozen=True)
class Controller:
    """Settings of the controller (docs/MODEL.md §3); a pytree whose leaves are the nominal model's
    ``mc_*``/``cc_*``, the actuators' ``tau_max`` (when set) and the sensors' ``seed`` (traced), every
    other field static (it fixes code paths or shapes).

    kind        ``"nn-do"`` (adaptive RBF network + disturbance observer, eq. 22) or ``"pd"``
                (the baseline τ = −Kp e1 − Kv ė1).
    n_nodes     N, the number of RBF nodes (eq. 13).
    centres     layout of the centres o_i ∈ R^{4n}: ``"diagonal"`` (default, [decision]:
                o_i = c_i (1, …, 1), c_i evenly spaced on [centre_low, centre_high]), ``"grid"``
                (c_i evenly spaced, each coordinate cycling through them at a different rate),
                ``"halton"`` or ``"random"`` (uniform in the box, seeded by ``centre_seed``).
    do_error    reference of the DO estimation error f̃_T used in the fitness: ``"paper"``
                (f̃_T = f̂_T − f_T with f_T from eq. 15, the default) or ``"drag"`` (f̂_T − f_dis).
    mc_*, cc_*  the known nominal model M_c = (mc_offset + mc_amplitude sin t) I,
                C_c = (cc_offset + cc_amplitude cos t) I (paper §5).
    rate_hz     the control rate (Hz): > 0 runs the controller as a computer would (docs/MODEL.md §7),
                every T_s = 1/rate_hz seconds, with a zero-order hold on the torque and one forward-Euler
                step of the weights (eq. 14) and of the observer (eq. 20) per sample; 0 (default): the
                paper's continuous-time controller.
    delay_samples  the torque computed at sample k is applied from sample k + delay_samples (0 by
                default; zero torque before the first one arrives). Sampled loop only.
    actuators   :class:`Actuators` (config section ``[actuators]``): the torque limits.
    sensors     :class:`Sensors` (config section ``[sensors]``): quantisation and noise of the samples.
    """

    kind: str = "nn-do"
    n_nodes: int = 128
    centres: str = "diagonal"
    centre_low: float = -3.0
    centre_high: float = 3.0
    centre_seed: int = 0
    do_error: str = "paper"
    mc_offset: float = 2.0
    mc_amplitude: float = 1.0
    cc_offset: float = 1.0
    cc_amplitude: float = 0.5
    rate_hz: float = 0.0
    delay_samples: int = 0
    actuators: Actuators = dataclasses.field(default_factory=Actuators)
    sensors: Sensors = dataclasses.field(default_factory=Sensors)

    @property
    def sampled(self) -> bool:
        """Whether the controller runs at a sample rate (``rate_hz > 0``) rather than continuously."""
        return self.rate_hz > 0


@dataclasses.dataclass(frozen=True)
class SimSettings:
    """Settings of the numerical simulation (docs/guide/accuracy.md); a pytree whose one
    leaf is ``max_speed`` (traced), every other field static (it fixes shapes or code paths). How a
    batch is spread over the machine is :class:`jaxuw.settings.EvaluatorSettings`, apart.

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

    dt: float = 1e-4
    integrator: str = "rk4"
    policy: str = "multirate"
    window_dt: float = 5e-4
    window_integrator: str = "qsrk5"
    coarse_dt: float = 2.5e-3
    coarse_integrator: str = "srk4"
    switch_margin: float = 2.0
    one_loop: bool = True
    kernel: str = "auto"
    stage_values: str = "stored"
    precision: str = "float64"
    max_speed: float = 50.0
    record_every: int = 100
    plant_dt: float = 1e-3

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


class Gains(NamedTuple):
    """The seven gains of the NN-DO controller (docs/MODEL.md §3): K1 = K1·I, K2 = K2·I, ψ, γ, μ, B.

    ``gamma`` has one entry per link. Leaves may carry a leading batch axis (a GA population).
    """

    K1: float
    K2: float
    psi: float
    gamma: Vec
    mu: float
    B: float

    def as_vector(self, xp=np):
        """The gains along a last axis of 5 + n in chromosome order (:func:`gain_names`): shape
        (…, 5 + n) for leaves of shape (…) and γ of shape (…, n). ``xp``: ``numpy`` or ``jax.numpy``."""
        scalars = [xp.asarray(v)[..., None] for v in (self.K1, self.K2, self.psi)]
        return xp.concatenate(
            [*scalars, xp.asarray(self.gamma), xp.asarray(self.mu)[..., None], xp.asarray(self.B)[..., None]],
            axis=-1,
        )

    @classmethod
    def from_vector(cls, v) -> Gains:
        """The inverse of :meth:`as_vector`: K1, K2, ψ, γ_1 … γ_n, μ, B along ``v``'s last axis."""
        return cls(K1=v[..., 0], K2=v[..., 1], psi=v[..., 2], gamma=v[..., 3:-2], mu=v[..., -2], B=v[..., -1])

    def as_dict(self) -> dict:
        """Gains by name, as plain floats (γ split into gamma1, gamma2, …)."""
        gamma = _tolist(self.gamma)
        values = (self.K1, self.K2, self.psi, *gamma, self.mu, self.B)
        return {k: float(v) for k, v in zip(gain_names(len(gamma)), values)}

    @classmethod
    def from_dict(cls, d: dict) -> Gains:
        gam = tuple(
            float(d[k]) for k in sorted((k for k in d if k.startswith("gamma")), key=lambda s: int(s[5:]))
        )
        return cls(float(d["K1"]), float(d["K2"]), float(d["psi"]), gam, float(d["mu"]), float(d["B"]))


class PDGains(NamedTuple):
    """Gains of the PD baseline τ = −Kp e1 − Kv ė1 (paper §5: Kp = 70, Kv = 30)."""

    Kp: float = 70.0
    Kv: float = 30.0


def _tolist(x):
    try:
        return [float(v) for v in x]
    except TypeError:
        return [float(x)]


#: The GA gains the paper reports (§5): `paper-ga`, labelled paper-GA in comparisons.
PAPER_GA = Gains(K1=1.0, K2=19.0, psi=470.0, gamma=(0.5625, 0.0566), mu=47.0, B=27.0)
#: Manually tuned gains reported by the paper (§5).
PAPER_MANUAL = Gains(K1=5.0, K2=20.0, psi=400.0, gamma=(0.5, 0.05), mu=40.0, B=20.0)
#: The paper's PD baseline.
PAPER_PD = PDGains(70.0, 30.0)

GAIN_PRESETS = {"paper-ga": PAPER_GA, "paper-manual": PAPER_MANUAL}

_register(Current)
_register(Plant, meta=("drag_area", "drag_model", "strip_points", "model"))
_register(Task, meta=("duration", "eval_window", "trajectory", "effort_weight"))
_register(Actuators)
_register(Sensors, meta=("position_noise", "velocity_noise", "encoder_counts"))
# the nominal model's four numbers, the torque limits and the noise seed are leaves (traced: a new
# value reuses the compiled rollout, and a batch of controllers can be vmapped); everything that
# chooses code paths or shapes is static
_register(SimSettings, meta=tuple(f.name for f in dataclasses.fields(SimSettings) if f.name != "max_speed"))
_register(
    Controller,
    meta=(
        "kind",
        "n_nodes",
        "centres",
        "centre_low",
        "centre_high",
        "centre_seed",
        "do_error",
        "rate_hz",
        "delay_samples",
    ),
)
