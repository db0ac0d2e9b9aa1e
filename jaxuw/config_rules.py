"""The schema's rules: the allowed values of each choice field, the allowed range of each number, and the
sampled loop's checks (used by :func:`jaxuw.config.validate`; every message names the field as the
TOML file writes it and says what is allowed); and how a result records and names the loop."""

from __future__ import annotations

import dataclasses
from typing import Any

from jaxuw.config_text import ConfigError
from jaxuw.params import Controller, Task

CHOICES = {
    ("controller", "kind"): ("nn-do", "pd"),
    ("controller", "centres"): ("diagonal", "grid", "halton", "random"),
    ("controller", "do_error"): ("paper", "drag"),
    **{
        ("sim", f): ("rk4", "dp5", "srk4", "qsrk5", "heun", "euler")
        for f in ("integrator", "coarse_integrator", "window_integrator")
    },
    ("sim", "policy"): ("multirate", "uniform"),
    ("sim", "kernel"): ("auto", "generic"),
    ("sim", "stage_values"): ("stored", "recomputed"),
    ("evaluator", "call_sizes"): ("auto", "split", "powers"),
    ("plant", "drag_model"): ("lumped", "strip"),
    ("plant", "drag_area"): ("projected", "disc"),
    ("task", "trajectory"): ("sine", "waypoints"),
    ("plant", "model"): ("auto", "closed-form", "generic"),
    ("sim", "precision"): ("float64", "float32"),
}

# (section, field) -> (test, allowed-text); fields absent here need only be finite numbers.
RULES = {
    ("plant", "m_dry"): (lambda v: v > 0, "> 0 kg"),
    ("plant", "length"): (lambda v: v > 0, "> 0 m"),
    ("plant", "radius"): (lambda v: v > 0, "> 0 m"),
    ("plant", "rho"): (lambda v: v >= 0, ">= 0 kg/m^3"),
    ("plant", "g"): (lambda v: v >= 0, ">= 0 m/s^2"),
    ("plant", "cd"): (lambda v: v >= 0, ">= 0"),
    ("plant", "ca"): (lambda v: v >= 0, ">= 0"),
    ("plant", "inertia_factor"): (lambda v: v >= 0, ">= 0 (0.25: eq. 30; 1/12: slender rod)"),
    ("plant", "net_weight"): (lambda v: 0 <= v <= 1, "in [0, 1] (0: dry weight, 1: net weight)"),
    ("plant", "strip_points"): (lambda v: 1 <= v <= 64, "an integer in [1, 64]"),
    ("task", "frequency"): (lambda v: v >= 0, ">= 0 rad/s"),
    ("task", "duration"): (lambda v: v > 0, "> 0 s"),
    ("task", "eval_window"): (lambda v: v > 0, "> 0 s"),
    ("controller", "n_nodes"): (lambda v: v >= 1, "an integer >= 1"),
    ("controller", "centre_seed"): (lambda v: v >= 0, "an integer >= 0"),
    ("controller", "rate_hz"): (lambda v: v >= 0, ">= 0 Hz (0: the continuous-time controller)"),
    ("controller", "delay_samples"): (lambda v: v >= 0, "an integer >= 0"),
    ("actuators", "tau_max"): (lambda v: v > 0, "> 0 N·m, one per joint"),
    ("sensors", "position_noise"): (lambda v: v >= 0, ">= 0 rad"),
    ("sensors", "velocity_noise"): (lambda v: v >= 0, ">= 0 rad/s"),
    ("sensors", "encoder_counts"): (
        lambda v: 0 <= v <= 2**40,
        "an integer in [0, 2^40] (0: no quantisation)",
    ),
    ("sensors", "seed"): (lambda v: 0 <= v < 2**31, "an integer in [0, 2^31 - 1]"),
    ("fitness", "effort_weight"): (lambda v: v >= 0, ">= 0 per N·m"),
    ("sim", "plant_dt"): (lambda v: v > 0, "> 0 s"),
    ("evaluator", "cache_max_mb"): (lambda v: v >= 0, ">= 0 MB (0: $JAXUW_CACHE_MAX_MB, else 2048)"),
    ("sim", "dt"): (lambda v: v > 0, "> 0 s"),
    ("sim", "coarse_dt"): (lambda v: v > 0, "> 0 s"),
    ("sim", "window_dt"): (lambda v: v > 0, "> 0 s"),
    ("sim", "switch_margin"): (lambda v: v >= 0, ">= 0 s"),
    ("sim", "max_speed"): (lambda v: v > 0, "> 0 rad/s"),
    ("sim", "record_every"): (lambda v: v >= 1, "an integer >= 1"),
    ("evaluator", "devices"): (lambda v: v >= 0, "an integer >= 0 (0: all local devices)"),
    ("gains", "mu"): (lambda v: v > 0, "> 0"),
    ("ga", "population"): (lambda v: 2 <= v <= 1_000_000, "an integer in [2, 1000000]"),
    ("ga", "generations"): (lambda v: v >= 1, "an integer >= 1"),
    ("ga", "mutation"): (lambda v: 0 <= v <= 1, "a probability in [0, 1]"),
    ("ga", "crossover"): (lambda v: 0 <= v <= 1, "a probability in [0, 1]"),
    ("ga", "tournament"): (lambda v: v >= 1, "an integer >= 1"),
    ("ga", "bits"): (lambda v: 2 <= v <= 30, "an integer in [2, 30]"),
    ("ga", "gamma_scale"): (lambda v: v > 0, "> 0"),
    ("ga", "seed"): (lambda v: v >= 0, "an integer >= 0"),
}


def validate_sampled(task: Task, ctrl: Controller, n: int) -> None:
    """The sampled loop's settings: a control period that divides the run into whole samples with at least
    one in the window, and settings of the sampled loop only where it runs."""
    tau_max = ctrl.actuators.tau_max
    if tau_max is not None and len(tau_max) != n:
        raise ConfigError(f"actuators.tau_max: must have {n} entries, one per joint (got {len(tau_max)})")
    if not ctrl.sampled:
        for field, on in (
            ("actuators.tau_max", tau_max is not None),
            ("controller.delay_samples", ctrl.delay_samples > 0),
            ("sensors.position_noise", ctrl.sensors.position_noise > 0),
            ("sensors.velocity_noise", ctrl.sensors.velocity_noise > 0),
            ("sensors.encoder_counts", ctrl.sensors.encoder_counts > 0),
        ):
            if on:
                raise ConfigError(
                    f"{field}: needs the sampled controller, controller.rate_hz > 0 (the continuous "
                    f"controller has no samples)"
                )
        return
    samples = task.duration * ctrl.rate_hz
    if samples < 1 or abs(samples - round(samples)) > 1e-6 * max(1.0, samples):
        raise ConfigError(
            f"controller.rate_hz: must give task.duration = {task.duration} s a whole number of control "
            f"periods, at least 1 (got {ctrl.rate_hz:g} Hz: {samples:.6g} periods)"
        )
    if task.eval_window * ctrl.rate_hz < 1 - 1e-9:
        raise ConfigError(
            f"controller.rate_hz: must be >= 1/task.eval_window = {1 / task.eval_window:g} Hz, so that "
            f"the evaluation window holds a sample (got {ctrl.rate_hz:g})"
        )
    if samples > 2**31 - 2:
        raise ConfigError(f"controller.rate_hz: at most 2^31 - 2 samples per simulation (got {samples:.3g})")
    if ctrl.delay_samples >= round(samples):
        raise ConfigError(
            f"controller.delay_samples: must be < the run's {round(samples)} samples "
            f"(got {ctrl.delay_samples})"
        )


def loop_settings(cfg) -> dict[str, Any]:
    """The loop's realism as a result file records it (``metrics.json``, ``best.json``): the control rate
    (0: the continuous-time controller), and for a sampled controller its delay, torque limits and
    sensors; and the fitness's effort weight."""
    ctrl = cfg.controller
    out: dict[str, Any] = {"rate_hz": ctrl.rate_hz}
    if ctrl.sampled:
        tau_max = ctrl.actuators.tau_max
        out.update(
            delay_samples=ctrl.delay_samples,
            tau_max=None if tau_max is None else [float(v) for v in tau_max],
            sensors=dataclasses.asdict(ctrl.sensors),
        )
    out["effort_weight"] = cfg.task.effort_weight
    return out


def describe_loop(cfg) -> str:
    """One line naming how the loop is simulated: the continuous loop's grid (:meth:`SimSettings.describe`)
    or the sampled controller's rate, delay, limits and sensors, e.g. ``controller at 1 kHz (zero-order
    hold), τ within ±50/±20 N·m, 16384-count encoder, velocity noise 0.05 rad/s; plant rk4 at ≤ 0.001 s``."""
    ctrl, sim = cfg.controller, cfg.sim
    if not ctrl.sampled:
        return sim.describe()
    parts = [f"controller at {ctrl.rate_hz / 1000:g} kHz (zero-order hold)"]
    if ctrl.delay_samples:
        parts.append(f"{ctrl.delay_samples}-sample delay")
    if ctrl.actuators.tau_max is not None:
        parts.append("τ within " + "/".join(f"±{v:g}" for v in ctrl.actuators.tau_max) + " N·m")
    s = ctrl.sensors
    if s.encoder_counts:
        parts.append(f"{s.encoder_counts}-count encoder")
    for name, v, unit in (("position", s.position_noise, "rad"), ("velocity", s.velocity_noise, "rad/s")):
        if v:
            parts.append(f"{name} noise {v:g} {unit}")
    return ", ".join(parts) + f"; plant {sim.integrator} at ≤ {sim.plant_dt:g} s"
