"""Parameter types of the system: the plant, the task and the gains (the controller's settings are
:mod:`jaxuw.config.controller`, the simulation's :mod:`jaxuw.config.sim`, the tuners'
:mod:`jaxuw.config.settings`).

Following brax / gymnax, the *model* (what does not change during a rollout) is kept apart from the
*state* that the scan carries (:mod:`jaxuw.sim.closed_loop`):

* :class:`Plant` (with its :class:`Current`) and the trajectory part of :class:`Task` are pytrees
  whose leaves are numbers or arrays, so a batch of plants or tasks can be ``vmap``-ed over.
* :class:`Gains` and :class:`PDGains` are ``NamedTuple`` pytrees: the GA's population is a
  :class:`Gains` whose leaves have a leading batch axis.
* The fields that fix shapes and code paths (number of steps, drag model, trajectory kind, and in
  the controller's and the simulation's settings the RBF layout, the integrator, dt …) are static
  (``jit``'s meta fields); the other numbers are traced leaves, so a new value reuses the compiled
  rollout. Each field says which in its :func:`~jaxuw.config.schema.param` entry.

Every default is the one of docs/MODEL.md (section numbers below are that document's).
Values are validated once, on the host, by :func:`jaxuw.config.validate` before anything is traced.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from jaxuw.config.schema import NOT_IN_THE_STEP, Spec, param, register
from jaxuw.config.text import ConfigError

Vec = tuple[float, ...]


def gain_names(n_links: int = 2) -> tuple[str, ...]:
    """The tuned gains' names in chromosome order (docs/MODEL.md §5): K1, K2, psi, gamma1 …
    gamma_n, mu, B; the one definition of that order (:meth:`Gains.as_vector`, the GA's genes)."""
    return ("K1", "K2", "psi", *(f"gamma{j}" for j in range(1, n_links + 1)), "mu", "B")


#: Names of the seven tuned gains of the 2-link arm, in chromosome order (docs/MODEL.md §5).
GAIN_NAMES = gain_names(2)


@register
@dataclasses.dataclass(frozen=True)
class Current:
    """Water current v_w(t) (docs/MODEL.md §1, paper Fig. 5).

    .. math:: |v_w|(t) = b + s / (1 + e^{k (t_s - t)}) + a \\sin(\\omega t),\\quad
              v_w = |v_w| (\\cos\\theta, \\sin\\theta)

    Defaults give the paper's smooth step from 0.5 to 1.5 m/s near t = 34 s along +x.
    ``oscillation_amplitude``/``oscillation_frequency`` (m/s, rad/s) add an optional wave component
    (0 by default: not in the paper).
    """

    base: float = param(0.5, unit="m/s", doc="current speed before the step, b")
    step: float = param(1.0, unit="m/s", doc="height of the smooth step, s (the paper: 0.5 → 1.5 m/s)")
    step_time: float = param(34.0, unit="s", doc="time of the step's midpoint, t_s")
    steepness: float = param(5.0, unit="1/s", doc="steepness k of the logistic step 1/(1 + e^{k(t_s − t)})")
    direction: float = param(0.0, unit="rad", doc="direction θ of the current, from +x")
    oscillation_amplitude: float = param(
        0.0, unit="m/s", doc="amplitude a of an optional wave component a sin(ωt)"
    )
    oscillation_frequency: float = param(0.0, unit="rad/s", doc="frequency ω of the wave component")


@register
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

    m_dry: Vec = param(
        (2.0, 0.85),
        unit="kg",
        doc="dry mass of each link (one entry per link; the number of entries is the number of links)",
        check=lambda v: v > 0,
        allowed="> 0 kg",
    )
    length: Vec = param(
        (0.35, 0.31),
        unit="m",
        doc="length of each link (solid cylinder, centre of mass at l/2)",
        check=lambda v: v > 0,
        allowed="> 0 m",
    )
    radius: Vec = param(
        (0.1, 0.1),
        unit="m",
        doc="radius of each link's cylinder (volume π R² l)",
        check=lambda v: v > 0,
        allowed="> 0 m",
    )
    # [decision: not stated in the paper]
    rho: float = param(
        1000.0,
        unit="kg/m³",
        doc="water density; 0 gives the same arm in air (no added mass, buoyancy or drag)",
        check=lambda v: v >= 0,
        allowed=">= 0 kg/m^3",
    )
    g: float = param(
        9.81, unit="m/s²", doc="gravitational acceleration", check=lambda v: v >= 0, allowed=">= 0 m/s^2"
    )
    cd: float = param(0.82, doc="Morison drag coefficient C_d", check=lambda v: v >= 0, allowed=">= 0")
    current: Current = param(factory=Current, key=False)
    ca: float = param(
        1.0,
        doc="added-mass coefficient C_a: m_a = C_a ρ V (changes M only)",
        check=lambda v: v >= 0,
        allowed=">= 0",
    )
    inertia_factor: float = param(
        0.25,
        doc="link inertia about its centre I_c = inertia_factor · m l² (eq. 30: ¼; slender rod: 1/12)",
        check=lambda v: v >= 0,
        allowed=">= 0 (0.25: eq. 30; 1/12: slender rod)",
    )
    net_weight: float = param(
        0.0,
        doc="gravity acts on m_dry − net_weight · ρV: 0 the dry weight (the paper's G), 1 the net weight",
        check=lambda v: 0 <= v <= 1,
        allowed="in [0, 1] (0: dry weight, 1: net weight)",
    )
    drag_area: str = param(
        "projected",
        doc="lumped drag's area: `projected` 2 R l or `disc` π R²",
        choices=("projected", "disc"),
        static=True,
    )
    drag_model: str = param(
        "lumped",
        doc="`lumped` (the paper's, at each link's centre) or `strip` (strip theory along each link)",
        choices=("lumped", "strip"),
        static=True,
        fused=("lumped",),
    )
    strip_points: int = param(
        8,
        doc='Gauss–Legendre nodes per link for `drag_model = "strip"`',
        check=lambda v: 1 <= v <= 64,
        allowed="an integer in [1, 64]",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    model: str = param(
        "auto",
        doc="`auto`: the closed form of eqs. 30–31 for 2 links, the generic n-link model otherwise",
        choices=("auto", "closed-form", "generic"),
        static=True,
        fused=("auto", "closed-form"),
    )

    @property
    def n_links(self) -> int:
        return len(self.m_dry) if isinstance(self.m_dry, (tuple, list)) else int(self.m_dry.shape[-1])


#: The objective terms of the evaluation window (docs/MODEL.md §8), each per joint: the tracking error's
#: maximum and integrals, the applied torque's RMS, variation and share of samples at the limit, and
#: eq. 40's observer term ``do_error``, which needs the true disturbance (simulation only).
TERMS = ("e1_max", "e1_iae", "e1_ise", "e1_itae", "tau_rms", "tau_variation", "saturation", "do_error")


def parse_terms(field: str, value) -> tuple:
    """``[fitness] terms``' table ``{TERM = weight or [one weight per joint]}`` as (name, weights) pairs
    (hashable: the objective is static); the names, signs and lengths are checked by validation."""
    if not isinstance(value, dict):
        raise ConfigError(
            f"{field}: must be a table of TERM = weight, e.g. {{e1_itae = 1.0}} (got {value!r})"
        )
    out = []
    for name, w in value.items():
        ws = w if isinstance(w, (list, tuple)) else [w]
        if not ws or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in ws):
            raise ConfigError(
                f"{field}.{name}: must be a number or a list of numbers, one per joint (got {w!r})"
            )
        out.append((str(name), tuple(float(x) for x in ws)))
    return tuple(out)


def dump_terms(terms: tuple) -> dict:
    """The file form of :func:`parse_terms`' pairs."""
    return {name: list(ws) for name, ws in terms}


@register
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
    ``terms`` (config section ``[fitness]``, static, empty by default) replaces eq. 40 by a weighted sum
    of the window's objective terms (:data:`TERMS`, docs/MODEL.md §8).

    ``trajectory = "waypoints"``: φ_d is the C² cubic spline through (``waypoint_t``, ``waypoint_phi``),
    clamped (zero velocity at the first and last waypoint), with exact φ̇_d, φ̈_d from the spline; it
    holds the last waypoint after the last time (docs/MODEL.md §2). In a TOML file,
    ``waypoints = "path.csv"`` (columns t, phi1 … phin; relative to the TOML file) fills both fields
    and, unless ``duration`` is given, sets it to the last waypoint's time.
    """

    amplitude: Vec = param(
        (3.0, 3.0),
        unit="rad",
        doc="sine trajectory φ_d = offset + amplitude sin(frequency t + phase), per joint",
    )
    frequency: Vec = param(
        (0.5, 0.5),
        unit="rad/s",
        doc="frequency of each joint's sine",
        check=lambda v: v >= 0,
        allowed=">= 0 rad/s",
    )
    phase: Vec = param(
        (0.0, math.pi / 2), unit="rad", doc="phase of each joint's sine (the paper: 3 sin 0.5t, 3 cos 0.5t)"
    )
    offset: Vec = param((0.0, 0.0), unit="rad", doc="offset of each joint's sine")
    phi0: Vec | None = param(
        None, unit="rad", doc="initial joint angles; absent: start on the trajectory, φ(0) = φ_d(0)"
    )
    dphi0: Vec = param((0.0, 0.0), unit="rad/s", doc="initial joint velocities")
    duration: float = param(
        60.0,
        unit="s",
        doc="simulated time (with waypoints: the last waypoint's time unless given)",
        check=lambda v: v > 0,
        allowed="> 0 s",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    eval_window: float = param(
        10.0,
        unit="s",
        doc="the fitness and the reported maxima are taken over [duration − eval_window, duration]",
        check=lambda v: v > 0,
        allowed="> 0 s",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    trajectory: str = param(
        "sine",
        doc="`sine` (the paper's) or `waypoints` (a clamped C² cubic spline through waypoints)",
        choices=("sine", "waypoints"),
        static=True,
    )
    waypoint_t: Vec | None = param(
        None,
        unit="s",
        doc="waypoint times, strictly increasing (written inline by a run; or use `waypoints`)",
    )
    waypoint_phi: tuple[Vec, ...] | None = param(
        None, unit="rad", doc="waypoint angles, one row per time and one column per joint"
    )
    spline: object | None = param(None, key=False)
    effort_weight: float = param(
        0.0,
        unit="1/(N·m)",
        doc="adds effort_weight · Σ_j RMS(τ_j over the window) to the eq.-40 fitness",
        check=lambda v: v >= 0,
        allowed=">= 0 per N·m",
        static=True,
        fused=NOT_IN_THE_STEP,
        table="fitness",
    )
    terms: tuple = param(
        (),
        doc="the objective instead of eq. 40: Σ weight · term over the joints, e.g. `{e1_itae = 1.0, "
        "tau_variation = 1e-4}`; empty: eq. 40 (docs/MODEL.md §8)",
        allowed="a table of TERM = weight ≥ 0 (or one weight per joint); TERM: " + ", ".join(TERMS),
        static=True,
        fused=NOT_IN_THE_STEP,
        table="fitness",
        parse=parse_terms,
        dump=dump_terms,
    )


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


_DESIGN = "finite (> 0 by the design conditions; others warn)"
#: The gains' entries of the schema (``[gains]``; a NamedTuple's fields carry no metadata): ``gamma1``
#: stands for every γ_j.
GAIN_SPECS = {
    "K1": Spec(
        unit="1/s",
        doc="gain of the virtual control α = −K1 e1 + φ̇_d (eq. 8; design condition K1 > 0)",
        allowed=_DESIGN,
    ),
    "K2": Spec(
        doc="gain of the velocity error e2 in the control law (eq. 22; K2 > 1)",
        allowed="finite (> 1 by the design conditions; others warn)",
    ),
    "psi": Spec(
        doc="learning rate ψ of the adaptive law of the network weights (eq. 14; ψ > 0)", allowed=_DESIGN
    ),
    "gamma1": Spec(
        doc="leakage γ_j of joint j's weights in the adaptive law (eq. 14), one key per joint: gamma1 … gamman",
        allowed=_DESIGN,
    ),
    "mu": Spec(doc="width μ of the Gaussian RBF nodes (eq. 13; μ > 0)", check=lambda v: v > 0, allowed="> 0"),
    "B": Spec(doc="gain B of the disturbance observer, Φ(e2) = B e2 (eqs. 18–20; B > 0)", allowed=_DESIGN),
}
#: The PD baseline's entries (``[pd_gains]``).
PD_GAIN_SPECS = {
    "Kp": Spec(unit="N·m/rad", doc="PD baseline's position gain"),
    "Kv": Spec(unit="N·m·s/rad", doc="PD baseline's velocity gain"),
}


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
