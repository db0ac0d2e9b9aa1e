"""The full configuration of a run and its host-side validation (its text forms: :mod:`jaxuw.config_text`).

A :class:`Config` gathers every parameter object. It maps one-to-one onto a TOML file::

    [plant]            m_dry, length, radius, rho, g, cd, ca, inertia_factor, net_weight, drag_area,
                       drag_model, strip_points, model
    [plant.current]    base, step, step_time, steepness, direction, oscillation_amplitude, …
    [task]             amplitude, frequency, phase, offset, phi0, dphi0, duration, eval_window,
                       trajectory, waypoints (a CSV file) or waypoint_t, waypoint_phi
    [controller]       kind, n_nodes, centres, centre_low, centre_high, centre_seed, do_error, mc_*, cc_*,
                       rate_hz, delay_samples
    [actuators]        tau_max                                  (controller.actuators)
    [sensors]          position_noise, velocity_noise, encoder_counts, seed   (controller.sensors)
    [fitness]          effort_weight                            (task.effort_weight)
    [sim]              dt, integrator, policy, window_dt, window_integrator, coarse_dt, coarse_integrator, …
    [gains]            K1, K2, psi, gamma1, gamma2, mu, B      (what ``simulate`` runs)
    [pd_gains]         Kp, Kv
    [ga]               population, generations, mutation, crossover, tournament, bits, gamma_scale,
                       elitism, seed
    [ga.genes.NAME]    low, high, scale, bits                   (per-gain search ranges)

:func:`validate` runs once, before anything is traced, and raises :class:`ConfigError` with one line
naming the field and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from jaxuw.config_rules import CHOICES, RULES, validate_sampled
from jaxuw.config_text import ConfigError, read_waypoints
from jaxuw.params import (
    GAIN_NAMES,
    PAPER_GA,
    PAPER_PD,
    Controller,
    Current,
    Gains,
    PDGains,
    Plant,
    SimSettings,
    Task,
    gain_names,
)
from jaxuw.settings import EvaluatorSettings, GASettings, GeneRange


@dataclasses.dataclass(frozen=True)
class Config:
    plant: Plant = dataclasses.field(default_factory=Plant)
    task: Task = dataclasses.field(default_factory=Task)
    controller: Controller = dataclasses.field(default_factory=Controller)
    sim: SimSettings = dataclasses.field(default_factory=SimSettings)
    gains: Gains = PAPER_GA
    pd_gains: PDGains = PAPER_PD
    ga: GASettings = dataclasses.field(default_factory=GASettings)
    evaluator: EvaluatorSettings = dataclasses.field(default_factory=EvaluatorSettings)

    def replace(self, **sections) -> Config:
        return dataclasses.replace(self, **sections)


SECTIONS = (
    "plant",
    "task",
    "controller",
    "actuators",
    "sensors",
    "fitness",
    "sim",
    "gains",
    "pd_gains",
    "ga",
    "evaluator",
)

#: Sections of the TOML file kept inside another parameter object: section -> (object, its field). The
#: [fitness] table's keys are fields of the task itself (``None``).
HOMES = {
    "actuators": ("controller", "actuators"),
    "sensors": ("controller", "sensors"),
    "fitness": ("task", None),
}
FITNESS_FIELDS = ("effort_weight",)
#: The name a nested object's fields have in messages: where the TOML file writes them.
_NESTED_NAMES = {"controller.actuators": "actuators", "controller.sensors": "sensors"}


# ------------------------------------------------------------------------------------ to/from dicts
def _plain(v):
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and getattr(v, "ndim", 1) == 0:
        return v.item()
    if hasattr(v, "tolist"):
        return v.tolist()
    return v


def _dc_dict(dc) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(dc):
        v = getattr(dc, f.name)
        out[f.name] = _dc_dict(v) if dataclasses.is_dataclass(v) else _plain(v)
    return out


def to_dict(cfg: Config) -> dict[str, Any]:
    """The full resolved configuration as nested plain Python values (``phi0 = None`` omitted)."""
    d = {name: _dc_dict(getattr(cfg, name)) for name in ("plant", "task", "controller", "sim")}
    d["actuators"] = {k: v for k, v in d["controller"].pop("actuators").items() if v is not None}
    d["sensors"] = d["controller"].pop("sensors")
    d["fitness"] = {k: d["task"].pop(k) for k in FITNESS_FIELDS}
    if d["task"]["phi0"] is None:
        del d["task"]["phi0"]
    del d["task"]["spline"]  # derived from the waypoints
    for k in ("waypoint_t", "waypoint_phi"):  # written inline: a run directory needs no CSV file
        if d["task"][k] is None:
            del d["task"][k]
    d["gains"] = cfg.gains.as_dict()
    d["pd_gains"] = {k: float(v) for k, v in cfg.pd_gains._asdict().items()}
    d["ga"] = _dc_dict(cfg.ga)
    genes = d["ga"].pop("genes")
    if genes:  # [ga.genes.NAME] tables; absent when the paper's box is used
        d["ga"]["genes"] = {
            k: {f: v for f, v in dataclasses.asdict(r).items() if v is not None} for k, r in genes.items()
        }
    d["evaluator"] = _dc_dict(cfg.evaluator)
    return d


def _gene_ranges(value, base) -> dict[str, Any]:
    """``[ga.genes.NAME]`` tables → {name: GeneRange}; the names and ranges are checked in :func:`validate`."""
    if not isinstance(value, dict):
        raise ConfigError("ga.genes: must be a table of gains, e.g. [ga.genes.K1] with low, high")
    out = dict(base)
    for name, tab in value.items():
        where = f"ga.genes.{name}"
        if not isinstance(tab, dict):
            raise ConfigError(f"{where}: must be a table with low, high (and scale, bits)")
        for k in tab:
            if k not in ("low", "high", "scale", "bits"):
                _unknown(f"{where}.", k, ["low", "high", "scale", "bits"])
        for k in ("low", "high"):
            if k not in tab:
                raise ConfigError(f"{where}.{k}: needed (the range is low … high, inclusive)")
        scale = tab.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise ConfigError(f"{where}.scale: must be one of linear, log (got {scale!r})")
        bits = tab.get("bits")
        if bits is not None and (isinstance(bits, bool) or not isinstance(bits, int)):
            raise ConfigError(f"{where}.bits: must be an integer in [1, 30] (got {bits!r})")
        out[name] = GeneRange(
            _number(f"{where}.low", tab["low"]), _number(f"{where}.high", tab["high"]), scale, bits
        )
    return out


def _field_names(cls):
    return [f.name for f in dataclasses.fields(cls)]


def _unknown(where: str, key: str, allowed, what: str = ""):
    """One line naming the unknown key, what is allowed and, if one is close, the likely intended key."""
    import difflib

    names = [a for a in allowed if a != "…"]
    close = [a for a in names if a.lower() == key.lower()] or difflib.get_close_matches(
        key, names, n=1, cutoff=0.6
    )
    hint = f"; did you mean {close[0]}?" if close else ""
    prefix = f"{what}: " if what else ""
    raise ConfigError(f"{prefix}unknown key '{where}{key}' (allowed: {', '.join(allowed)}){hint}")


def _coerce(section: str, name: str, value, default):
    """Check the type of one value against its default's type; returns the value in that type."""
    field = f"{section}.{name}"
    if (section, name) in CHOICES:
        allowed = CHOICES[(section, name)]
        if value not in allowed:
            raise ConfigError(f"{field}: must be one of {', '.join(allowed)} (got {value!r})")
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{field}: must be true or false (got {value!r})")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{field}: must be an integer (got {value!r})")
        return value
    if name == "waypoint_phi" and value is not None:
        if not isinstance(value, (list, tuple)) or not all(isinstance(r, (list, tuple)) for r in value):
            raise ConfigError(f"{field}: must be a list of rows, one per waypoint, each one angle per link")
        return tuple(tuple(_number(field, v) for v in r) for r in value)
    if isinstance(default, (tuple, list)) or (
        name in ("phi0", "waypoint_t", "tau_max") and value is not None
    ):
        if not isinstance(value, (list, tuple)) or len(value) < 1:
            raise ConfigError(f"{field}: must be a list of numbers, one per link (got {value!r})")
        return tuple(_number(field, v) for v in value)
    return _number(field, value)


def _number(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{field}: must be a number (got {value!r})")
    if not math.isfinite(value):
        raise ConfigError(f"{field}: must be a finite number (got {value!r})")
    return float(value)


def _build(cls, section: str, data: dict[str, Any], base, n_links: int | None = None):
    names = _field_names(cls)
    kw = {}
    if section == "task" and "waypoints" in data:  # a CSV file: inline waypoints (and the duration)
        data = dict(data)
        path = data.pop("waypoints")
        if not isinstance(path, str):
            raise ConfigError(f"task.waypoints: must be a file name (got {path!r})")
        wt, wphi = read_waypoints(path, n_links)
        data.setdefault("waypoint_t", list(wt))
        data.setdefault("waypoint_phi", [list(r) for r in wphi])
        data.setdefault("trajectory", "waypoints")
        data.setdefault("duration", wt[-1])
    for key, value in data.items():
        if key not in names:
            _unknown(f"{section}.", key, names)
        default = getattr(base, key)
        if section == "ga" and key == "genes":
            kw[key] = _gene_ranges(value, default)
        elif dataclasses.is_dataclass(default):
            if not isinstance(value, dict):
                raise ConfigError(f"{section}.{key}: must be a table")
            kw[key] = _build(type(default), f"{section}.{key}", value, default)
        else:
            kw[key] = _coerce(section, key, value, default)
    return dataclasses.replace(base, **kw)


def from_dict(data: dict[str, Any], base: Config | None = None) -> Config:
    """Build a validated :class:`Config` from nested dicts, on top of ``base`` (default: the paper's)."""
    cfg = base or Config()
    if not isinstance(data, dict):
        raise ConfigError("configuration must be a table of sections")
    kw, nested = {}, []
    # the task after the plant: a waypoints file is checked against the arm's number of links
    for section, values in sorted(data.items(), key=lambda item: item[0] == "task"):
        if section not in SECTIONS:
            _unknown("", section, SECTIONS)
        if not isinstance(values, dict):
            raise ConfigError(f"{section}: must be a table, e.g. [{section}]")
        if section in HOMES:
            nested.append((section, values))
        elif section == "gains":
            kw["gains"] = parse_gains(values, cfg.gains)
        elif section == "pd_gains":
            kw["pd_gains"] = parse_pd_gains(values, cfg.pd_gains)
        else:
            n = len(kw.get("plant", cfg.plant).m_dry)
            kw[section] = _build(type(getattr(cfg, section)), section, values, getattr(cfg, section), n)
    for section, values in nested:  # on top of their object's own section
        home, attr = HOMES[section]
        obj = kw.get(home, getattr(cfg, home))
        if attr is None:
            for key in values:
                if key not in FITNESS_FIELDS:
                    _unknown(f"{section}.", key, FITNESS_FIELDS)
            kw[home] = dataclasses.replace(
                obj, **{k: _coerce(section, k, v, getattr(obj, k)) for k, v in values.items()}
            )
        else:
            part = getattr(obj, attr)
            kw[home] = dataclasses.replace(obj, **{attr: _build(type(part), section, values, part)})
    cfg = cfg.replace(**kw)
    validate(cfg)
    return cfg


def parse_gains(
    values: dict[str, Any], base: Gains = PAPER_GA, what: str = "", n_links: int | None = None
) -> Gains:
    """Gains from ``{name: value}`` with names among K1, K2, psi, gamma1, gamma2, mu, B (one γ per link:
    with ``n_links`` given, exactly gamma1 … gamma{n_links}). ``what`` names the flag in errors."""
    d = base.as_dict()
    allowed = None if n_links is None else list(gain_names(n_links))
    for k, v in values.items():
        known = (
            k in allowed
            if allowed
            else (k in d or (k.startswith("gamma") and k[5:].isdigit() and int(k[5:]) >= 1))
        )
        if not known:
            _unknown("gains." if not what else "", k, allowed or [*GAIN_NAMES, "gamma3", "…"], what)
        d[k] = _number(f"gains.{k}", v)
    n = max(int(k[5:]) for k in d if k.startswith("gamma"))
    missing = [f"gamma{j}" for j in range(1, n + 1) if f"gamma{j}" not in d]
    if missing:
        raise ConfigError(f"gains.{missing[0]}: needed, since gamma{n} is given (one γ per link)")
    return Gains.from_dict(d)


def parse_pd_gains(values: dict[str, Any], base: PDGains = PAPER_PD) -> PDGains:
    d = base._asdict()
    for k, v in values.items():
        if k not in d:
            _unknown("pd_gains.", k, list(d))
        d[k] = _number(f"pd_gains.{k}", v)
    return PDGains(**d)


# ------------------------------------------------------------------------------------ validation
def _check(section, name, value):
    rule = RULES.get((section, name))
    if rule is None or value is None:
        return
    test, allowed = rule
    for v in value if isinstance(value, (tuple, list)) else (value,):
        if not test(v):
            raise ConfigError(f"{section}.{name}: must be {allowed} (got {_plain(value)!r})")


def _check_dc(section, dc):
    for f in dataclasses.fields(dc):
        v = getattr(dc, f.name)
        if dataclasses.is_dataclass(v):
            inner = f"{section}.{f.name}"
            _check_dc(_NESTED_NAMES.get(inner, inner), v)
        else:
            _check("fitness" if section == "task" and f.name in FITNESS_FIELDS else section, f.name, v)


def is_validated(cfg: Config) -> bool:
    """Whether ``cfg`` has passed :func:`validate` as it is now (every :func:`from_dict` result has)."""
    return getattr(cfg, "_jaxuw_validated", None) == repr(cfg)


def validate(cfg: Config) -> None:
    """Raise :class:`ConfigError` for the first invalid field of ``cfg`` (host side, before tracing).

    A Config that passed is marked valid with its contents (:func:`is_validated`): a library entry
    point given it unchanged (``tune``, ``evaluate``, the driver …) does not check it again, a changed
    copy (``cfg.replace``) or changed contents (``ga.genes`` is a dict) are checked afresh."""
    if is_validated(cfg):
        return
    _check_all(cfg)
    object.__setattr__(cfg, "_jaxuw_validated", repr(cfg))  # the contents it passed with


def _check_all(cfg: Config) -> None:
    for section in ("plant", "task", "controller", "sim", "ga", "evaluator"):
        _check_dc(section, getattr(cfg, section))
    for name, value in cfg.gains.as_dict().items():
        _check("gains", name, value)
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
            if isinstance(v, (tuple, list)) and len(v) != n and f.name not in ("waypoint_t", "waypoint_phi"):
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
            _unknown("ga.genes.", name, names)
        if not (math.isfinite(r.low) and math.isfinite(r.high)) or r.low >= r.high:
            raise ConfigError(
                f"{where}: must have low < high, both finite (got low = {r.low}, high = {r.high})"
            )
        if r.scale == "log" and r.low <= 0:
            raise ConfigError(f'{where}.low: must be > 0 with scale = "log" (got {r.low})')
        if r.bits is not None and not 1 <= r.bits <= 30:
            raise ConfigError(f"{where}.bits: must be an integer in [1, 30] (got {r.bits})")
        floor = 1.0 if name == "K2" else 0.0
        if r.high <= floor:
            raise ConfigError(
                f"{where}.high: must be > {floor:g}, the design condition {name} > {floor:g} (got {r.high})"
            )
    validate_sampled(task, ctrl, n)


__all__ = [
    "Config",
    "ConfigError",
    "Current",
    "from_dict",
    "to_dict",
    "validate",
    "is_validated",
    "parse_gains",
    "parse_pd_gains",
]
