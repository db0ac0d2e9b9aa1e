"""The sampled loop's checks (used by :func:`jaxuw.config.validate`; every message names the field as
the TOML file writes it and says what is allowed), and how a result records and names the loop. Each
field's own allowed values and range are its schema entry (:mod:`jaxuw.config.schema`)."""

from __future__ import annotations

import dataclasses
from typing import Any

from jaxuw.config.controller import Controller
from jaxuw.config.params import Task
from jaxuw.config.text import ConfigError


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
            ("controller.weight_bound", ctrl.weight_bound is not None),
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
