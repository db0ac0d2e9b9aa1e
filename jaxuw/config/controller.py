"""The controller's settings: the control law, its sample rate, the actuators' limits and the sensors
(config sections ``[controller]``, ``[actuators]``, ``[sensors]``; docs/MODEL.md §3 and §7)."""

from __future__ import annotations

import dataclasses

from jaxuw.config.params import Vec
from jaxuw.config.schema import NOT_IN_THE_STEP, param, register


@register
@dataclasses.dataclass(frozen=True)
class Actuators:
    """The joint actuators' limits (config section ``[actuators]``, docs/MODEL.md §7).

    tau_max   per-joint torque limit (N·m), one entry per joint; the controller's torque is clipped to
              ±tau_max before the plant and the disturbance observer see it. ``None`` (default):
              unlimited. Needs the sampled loop (``controller.rate_hz > 0``).
    """

    tau_max: Vec | None = param(
        None,
        unit="N·m",
        doc="torque limit per joint, one entry per joint; absent: unlimited (digital loop only)",
        check=lambda v: v > 0,
        allowed="> 0 N·m, one per joint",
        fused=NOT_IN_THE_STEP,
    )


@register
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

    position_noise: float = param(
        0.0,
        unit="rad",
        doc="standard deviation of the Gaussian noise on each sampled angle",
        check=lambda v: v >= 0,
        allowed=">= 0 rad",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    velocity_noise: float = param(
        0.0,
        unit="rad/s",
        doc="standard deviation of the Gaussian noise on each sampled velocity",
        check=lambda v: v >= 0,
        allowed=">= 0 rad/s",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    encoder_counts: int = param(
        0,
        unit="counts/rev",
        doc="angles rounded to multiples of 2π/encoder_counts; 0: no quantisation",
        check=lambda v: 0 <= v <= 2**40,
        allowed="an integer in [0, 2^40] (0: no quantisation)",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    seed: int = param(
        0,
        doc="seed of the sensor noise (the same seed gives the same noise, bit for bit)",
        check=lambda v: 0 <= v < 2**31,
        allowed="an integer in [0, 2^31 - 1]",
        fused=NOT_IN_THE_STEP,
    )

    @property
    def noisy(self) -> bool:
        return self.position_noise > 0 or self.velocity_noise > 0


@register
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
    weight_bound  an optional bound on each joint's row of Ŵ: after each Euler step of eq. 14 the row is
                projected onto the ball ‖Ŵ_j‖₂ ≤ weight_bound (bounded adaptation; not in the paper).
                Sampled loop only; ``None`` (default): the paper's law.
    actuators   :class:`Actuators` (config section ``[actuators]``): the torque limits.
    sensors     :class:`Sensors` (config section ``[sensors]``): quantisation and noise of the samples.
    """

    kind: str = param(
        "nn-do",
        doc="`nn-do` (adaptive RBF network + disturbance observer, eq. 22) or `pd` (τ = −Kp e1 − Kv ė1)",
        choices=("nn-do", "pd"),
        static=True,
        fused=("nn-do",),
    )
    n_nodes: int = param(
        128,
        doc="N, the number of RBF nodes (eq. 13)",
        check=lambda v: v >= 1,
        allowed="an integer >= 1",
        static=True,
    )
    centres: str = param(
        "diagonal",
        doc="layout of the RBF centres: `diagonal` o_i = c_i (1, …, 1), `grid`, `halton` or `random`",
        choices=("diagonal", "grid", "halton", "random"),
        static=True,
        fused=("diagonal",),
    )
    centre_low: float = param(-3.0, doc="lowest centre coordinate c_1", static=True)
    centre_high: float = param(3.0, doc="highest centre coordinate c_N", static=True)
    centre_seed: int = param(
        0,
        doc="seed of the `random` centres",
        check=lambda v: v >= 0,
        allowed="an integer >= 0",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    do_error: str = param(
        "paper",
        doc="reference of the DO error f̃_T in the fitness: `paper` (f_T of eq. 15) or `drag` (f_dis)",
        choices=("paper", "drag"),
        static=True,
    )
    mc_offset: float = param(
        2.0, unit="kg·m²", doc="nominal inertia M_c = (mc_offset + mc_amplitude sin t) I"
    )
    mc_amplitude: float = param(1.0, unit="kg·m²", doc="amplitude of M_c's oscillation")
    cc_offset: float = param(
        1.0, unit="kg·m²/s", doc="nominal Coriolis matrix C_c = (cc_offset + cc_amplitude cos t) I"
    )
    cc_amplitude: float = param(0.5, unit="kg·m²/s", doc="amplitude of C_c's oscillation")
    rate_hz: float = param(
        0.0,
        unit="Hz",
        doc="control rate: > 0 runs the digital controller every 1/rate_hz s; 0 the continuous-time one",
        check=lambda v: v >= 0,
        allowed=">= 0 Hz (0: the continuous-time controller)",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    delay_samples: int = param(
        0,
        unit="samples",
        doc="the torque computed at sample k is applied from sample k + delay_samples",
        check=lambda v: v >= 0,
        allowed="an integer >= 0",
        static=True,
        fused=NOT_IN_THE_STEP,
    )
    weight_bound: float | None = param(
        None,
        doc="after each update, each joint's weight row Ŵ_j ← Ŵ_j · min(1, bound/‖Ŵ_j‖₂) (digital loop only); "
        "absent: the paper's unbounded law",
        check=lambda v: v > 0,
        allowed="> 0 (absent: the paper's law)",
        fused=NOT_IN_THE_STEP,
    )
    actuators: Actuators = param(factory=Actuators, fused=NOT_IN_THE_STEP, key=False, table="actuators")
    sensors: Sensors = param(factory=Sensors, fused=NOT_IN_THE_STEP, key=False, table="sensors")

    @property
    def sampled(self) -> bool:
        """Whether the controller runs at a sample rate (``rate_hz > 0``) rather than continuously."""
        return self.rate_hz > 0
