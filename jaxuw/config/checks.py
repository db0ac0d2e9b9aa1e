"""Host-side validation of a :class:`~jaxuw.config.Config`: each value against its field's entry of the
schema (:mod:`jaxuw.config.schema`), then the checks that relate fields to each other (and the sampled
loop's, :func:`jaxuw.config.rules.validate_sampled`). Every message names the field as the TOML file
writes it and says what is allowed."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from jaxuw.config.params import GAIN_SPECS, TERMS, gain_names
from jaxuw.config.rules import validate_sampled
from jaxuw.config.schema import Spec, specs
from jaxuw.config.text import ConfigError


def plain(v):
    """A value as plain Python (tuples as lists, 0-d arrays as numbers)."""
    if isinstance(v, (tuple, list)):
        return [plain(x) for x in v]
    if hasattr(v, "item") and getattr(v, "ndim", 1) == 0:
        return v.item()
    if hasattr(v, "tolist"):
        return v.tolist()
    return v


def number(field: str, value) -> float:
    """``value`` as a float, or one error line naming ``field`` (not a number, not finite)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{field}: must be a number (got {value!r})")
    if not math.isfinite(value):
        raise ConfigError(f"{field}: must be a finite number (got {value!r})")
    return float(value)


def unknown_key(where: str, key: str, allowed, what: str = ""):
    """One line naming the unknown key, what is allowed and, if one is close, the likely intended key."""
    import difflib

    names = [a for a in allowed if a != "…"]
    close = [a for a in names if a.lower() == key.lower()] or difflib.get_close_matches(
        key, names, n=1, cutoff=0.6
    )
    hint = f"; did you mean {close[0]}?" if close else ""
    prefix = f"{what}: " if what else ""
    raise ConfigError(f"{prefix}unknown key '{where}{key}' (allowed: {', '.join(allowed)}){hint}")


def gain_spec(name: str) -> Spec:
    """The schema's entry of one gain (``gamma1`` stands for every γ_j)."""
    return GAIN_SPECS["gamma1" if name.startswith("gamma") else name]


def check_value(field: str, spec: Spec, value: Any) -> None:
    """``value`` (each entry of a list) against ``spec``'s choices and check; ``None`` passes."""
    if value is None:
        return
    if spec.choices is not None and value not in spec.choices:
        raise ConfigError(f"{field}: must be one of {', '.join(spec.choices)} (got {value!r})")
    if spec.check is None:
        return
    for v in value if isinstance(value, (tuple, list)) else (value,):
        if not spec.check(v):
            raise ConfigError(f"{field}: must be {spec.allowed} (got {plain(value)!r})")


def check_fields(table: str, obj) -> None:
    """Every field of a parameter object against its entry; a nested object under its own table
    (``plant.current``, or the field's ``table``: ``[actuators]``), a key kept in another table under that
    one (``fitness.effort_weight``)."""
    for name, spec in specs(type(obj)).items():
        v = getattr(obj, name)
        if dataclasses.is_dataclass(v):
            check_fields(spec.table or f"{table}.{name}", v)
        else:
            check_value(f"{spec.table or table}.{name}", spec, v)


def is_validated(cfg) -> bool:
    """Whether ``cfg`` has passed :func:`validate` as it is now (every :func:`from_dict` result has)."""
    return getattr(cfg, "_jaxuw_validated", None) == repr(cfg)


def validate(cfg) -> None:
    """Raise :class:`ConfigError` for the first invalid field of ``cfg`` (host side, before tracing).

    A Config that passed is marked valid with its contents (:func:`is_validated`): a library entry
    point given it unchanged (``tune``, ``evaluate``, the driver …) does not check it again, a changed
    copy (``cfg.replace``) or changed contents (``ga.genes`` is a dict) are checked afresh."""
    if is_validated(cfg):
        return
    check_all(cfg)
    object.__setattr__(cfg, "_jaxuw_validated", repr(cfg))  # the contents it passed with


def check_all(cfg) -> None:
    """Every check of :func:`validate`, the marker aside."""
    for section in ("plant", "task", "controller", "sim", "ga", "evaluator"):
        check_fields(section, getattr(cfg, section))
    for name, value in cfg.gains.as_dict().items():
        check_value(f"gains.{name}", gain_spec(name), value)
        if not math.isfinite(value):
            raise ConfigError(f"gains.{name}: must be a finite number (got {value!r})")
    n = len(cfg.plant.m_dry)
    if n < 2:
        raise ConfigError(f"plant.m_dry: must have one entry per link, at least 2 (got {n})")
    if n != 2 and cfg.plant.model == "closed-form":
        raise ConfigError(f"plant.model: closed-form is the 2-link model; use auto or generic for {n} links")
    if cfg.plant.drag_model == "strip" and cfg.plant.drag_area != "projected":
        raise ConfigError(
            "plant.drag_area: strip drag integrates 2R per unit length; drag_area applies to lumped drag only"
        )
    if n != 2 and cfg.plant.drag_model == "strip":
        raise ConfigError(f"plant.drag_model: strip is implemented for 2 links (got {n}); use lumped")
    for sec, dc in (("plant", cfg.plant), ("task", cfg.task)):
        for f in dataclasses.fields(dc):
            v = getattr(dc, f.name)
            per_link = f.name not in ("waypoint_t", "waypoint_phi") and specs(type(dc))[f.name].parse is None
            if isinstance(v, (tuple, list)) and len(v) != n and per_link:
                raise ConfigError(f"{sec}.{f.name}: must have {n} entries, one per link (got {len(v)})")
    if len(cfg.gains.gamma) != n:
        raise ConfigError(f"gains: need gamma1..gamma{n}, one per link (got {len(cfg.gains.gamma)})")
    task, sim, ctrl, ga = cfg.task, cfg.sim, cfg.controller, cfg.ga
    if task.trajectory == "waypoints":
        if task.waypoint_t is None or task.waypoint_phi is None:
            raise ConfigError(
                'task.waypoints: trajectory = "waypoints" needs a waypoints file (or waypoint_t and '
                "waypoint_phi)"
            )
        wt, wphi = task.waypoint_t, task.waypoint_phi
        if len(wt) < 2 or len(wphi) != len(wt):
            raise ConfigError(
                f"task.waypoint_phi: needs one row per waypoint time, at least 2 (got {len(wphi)} rows "
                f"for {len(wt)} times)"
            )
        if any(len(r) != n for r in wphi):
            raise ConfigError(f"task.waypoint_phi: each row needs {n} angles, one per link")
        if any(b <= a for a, b in zip(wt, wt[1:])):
            raise ConfigError("task.waypoint_t: must be strictly increasing")
    if task.eval_window > task.duration:
        raise ConfigError(
            f"task.duration: must be >= task.eval_window = {task.eval_window} s (got {task.duration})"
        )
    for field in ("dt", "window_dt") if sim.policy == "multirate" else ("dt",):
        h = getattr(sim, field)
        steps = task.duration / h
        if h > task.duration or abs(steps - round(steps)) > 1e-6:
            raise ConfigError(
                f"sim.{field}: must be in (0, task.duration = {task.duration}] s and divide it into "
                f"whole steps (got {h})"
            )
        if steps > 2**31 - 2:
            raise ConfigError(f"sim.{field}: at most 2^31 - 2 steps per simulation (got {steps:.3g} steps)")
    if ctrl.centre_low >= ctrl.centre_high:
        raise ConfigError(
            f"controller.centre_high: must be > centre_low = {ctrl.centre_low} (got {ctrl.centre_high})"
        )
    if ctrl.mc_offset <= abs(ctrl.mc_amplitude):
        raise ConfigError(
            f"controller.mc_offset: must be > |mc_amplitude| = {abs(ctrl.mc_amplitude)} so M_c stays "
            f"positive (got {ctrl.mc_offset})"
        )
    names = gain_names(n)
    for name, r in ga.genes.items():
        where = f"ga.genes.{name}"
        if name not in names:
            unknown_key("ga.genes.", name, names)
        if not (math.isfinite(r.low) and math.isfinite(r.high)) or r.low >= r.high:
            raise ConfigError(
                f"{where}: must have low < high, both finite (got low = {r.low}, high = {r.high})"
            )
        if r.scale == "log" and r.low <= 0:
            raise ConfigError(f'{where}.low: must be > 0 with scale = "log" (got {r.low})')
        check_fields(where, r)
        floor = 1.0 if name == "K2" else 0.0
        if r.high <= floor:
            raise ConfigError(
                f"{where}.high: must be > {floor:g}, the design condition {name} > {floor:g} (got {r.high})"
            )
    check_terms(task, n)
    validate_sampled(task, ctrl, n)


def check_terms(task, n: int) -> None:
    """``[fitness] terms``: known names, each with one weight or one per joint, every weight finite and
    >= 0 (not all 0), and no eq.-40 effort term beside them (``tau_rms`` is the effort term there)."""
    if not task.terms:
        return
    pairs = isinstance(task.terms, tuple) and all(
        isinstance(p, tuple) and len(p) == 2 and isinstance(p[1], tuple) for p in task.terms
    )
    if not pairs:
        raise ConfigError(
            "fitness.terms: must be (name, weights) pairs of tuples, as jaxuw.config.params.parse_terms "
            f"gives for a table (got {task.terms!r})"
        )
    for name, ws in task.terms:
        if name not in TERMS:
            unknown_key("fitness.terms.", name, TERMS)
        if len(ws) not in (1, n):
            raise ConfigError(
                f"fitness.terms.{name}: must be one weight or {n}, one per joint (got {len(ws)})"
            )
        if not all(math.isfinite(w) and w >= 0 for w in ws):
            raise ConfigError(f"fitness.terms.{name}: every weight must be finite and >= 0 (got {list(ws)})")
    if not any(w > 0 for _, ws in task.terms for w in ws):
        raise ConfigError("fitness.terms: at least one weight must be > 0")
    if task.effort_weight > 0:
        raise ConfigError(
            "fitness.effort_weight: adds to eq. 40 only; with fitness.terms, weight the effort as "
            f"terms.tau_rms (got effort_weight = {task.effort_weight:g})"
        )
