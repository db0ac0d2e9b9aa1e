"""The full configuration of a run: :class:`Config`, and its dict forms (:func:`to_dict`,
:func:`from_dict`), which a TOML file maps onto one-to-one (the table list: :mod:`jaxuw.config`)."""

from __future__ import annotations

import dataclasses
from typing import Any

from jaxuw.config.checks import number, plain, unknown_key, validate
from jaxuw.config.controller import Actuators, Controller, Sensors
from jaxuw.config.params import (
    GAIN_NAMES,
    PAPER_GA,
    PAPER_PD,
    Current,
    Gains,
    PDGains,
    Plant,
    Task,
    gain_names,
)
from jaxuw.config.schema import Spec, specs
from jaxuw.config.settings import EvaluatorSettings, GASettings, GeneRange
from jaxuw.config.sim import SimSettings
from jaxuw.config.text import ConfigError, read_waypoints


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

#: Each table of the file with its parameter type (``ga.genes.NAME``: one table per gain).
TYPES = {
    "plant": Plant,
    "plant.current": Current,
    "task": Task,
    "controller": Controller,
    "actuators": Actuators,
    "sensors": Sensors,
    "sim": SimSettings,
    "ga": GASettings,
    "ga.genes.NAME": GeneRange,
    "evaluator": EvaluatorSettings,
}


def _homes() -> dict[str, tuple[str, str | None]]:
    """The tables kept inside another section's object, from the fields' ``table``: table -> (section,
    the field that holds the table's object), or (section, ``None``) for keys that are fields of the
    section's object itself ([fitness])."""
    out = {}
    for section in ("plant", "task", "controller", "sim", "ga", "evaluator"):
        for f in dataclasses.fields(TYPES[section]):
            table = specs(TYPES[section])[f.name].table
            if table is not None:
                out[table] = (section, f.name if dataclasses.is_dataclass(f.default_factory) else None)
    return out


#: Sections of the TOML file kept inside another parameter object: section -> (object, its field). The
#: [fitness] table's keys are fields of the task itself (``None``).
HOMES = _homes()
#: The [fitness] table's keys (fields of :class:`~jaxuw.config.params.Task`).
FITNESS_FIELDS = tuple(n for n, s in specs(Task).items() if s.table == "fitness")


# ------------------------------------------------------------------------------------ to/from dicts
def _dc_dict(dc) -> dict[str, Any]:
    """A parameter object's fields as plain values; a field that is ``None`` (absent: ``phi0``,
    ``tau_max``, ``weight_bound`` …) is left out, as a file leaves it out."""
    out = {}
    for name, spec in specs(type(dc)).items():
        v = getattr(dc, name)
        if v is None:
            continue
        out[name] = _dc_dict(v) if dataclasses.is_dataclass(v) else spec.dump(v) if spec.dump else plain(v)
    return out


def to_dict(cfg: Config) -> dict[str, Any]:
    """The full resolved configuration as nested plain Python values (the fields that are ``None``, as
    ``phi0``, omitted; waypoints written inline: a run directory needs no CSV file)."""
    d = {name: _dc_dict(getattr(cfg, name)) for name in ("plant", "task", "controller", "sim")}
    d["actuators"] = d["controller"].pop("actuators")
    d["sensors"] = d["controller"].pop("sensors")
    d["fitness"] = {k: d["task"].pop(k) for k in FITNESS_FIELDS}
    d["task"].pop("spline", None)  # derived from the waypoints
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
    fields, spec = dataclasses.fields(GeneRange), specs(GeneRange)
    keys = [f.name for f in fields]
    out = dict(base)
    for name, tab in value.items():
        where = f"ga.genes.{name}"
        if not isinstance(tab, dict):
            raise ConfigError(f"{where}: must be a table with low, high (and scale, bits)")
        for k in tab:
            if k not in keys:
                unknown_key(f"{where}.", k, keys)
        for f in fields:
            if f.default is dataclasses.MISSING and f.name not in tab:
                raise ConfigError(f"{where}.{f.name}: needed (the range is low … high, inclusive)")
        bits = tab.get("bits")
        if bits is not None and (isinstance(bits, bool) or not isinstance(bits, int)):
            raise ConfigError(f"{where}.bits: must be {spec['bits'].allowed} (got {bits!r})")
        kw = {k: _coerce(where, k, v, "linear", spec[k]) for k, v in tab.items() if k == "scale"}
        kw.update({k: number(f"{where}.{k}", tab[k]) for k in ("low", "high")})
        out[name] = GeneRange(**kw, bits=bits)
    return out


def _field_names(cls):
    return [f.name for f in dataclasses.fields(cls)]


def _coerce(section: str, name: str, value, default, spec: Spec):
    """Check the type of one value against its default's type (and its field's choices); returns the
    value in that type."""
    field = f"{section}.{name}"
    if spec.parse is not None:
        return spec.parse(field, value)
    if spec.choices is not None:
        allowed = spec.choices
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
        return tuple(tuple(number(field, v) for v in r) for r in value)
    if isinstance(default, (tuple, list)) or (
        name in ("phi0", "waypoint_t", "tau_max") and value is not None
    ):
        if not isinstance(value, (list, tuple)) or len(value) < 1:
            raise ConfigError(f"{field}: must be a list of numbers, one per link (got {value!r})")
        return tuple(number(field, v) for v in value)
    return number(field, value)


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
            unknown_key(f"{section}.", key, names)
        default = getattr(base, key)
        if section == "ga" and key == "genes":
            kw[key] = _gene_ranges(value, default)
        elif dataclasses.is_dataclass(default):
            if not isinstance(value, dict):
                raise ConfigError(f"{section}.{key}: must be a table")
            kw[key] = _build(type(default), f"{section}.{key}", value, default)
        else:
            kw[key] = _coerce(section, key, value, default, specs(cls)[key])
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
            unknown_key("", section, SECTIONS)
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
                    unknown_key(f"{section}.", key, FITNESS_FIELDS)
            spec = specs(type(obj))
            kw[home] = dataclasses.replace(
                obj, **{k: _coerce(section, k, v, getattr(obj, k), spec[k]) for k, v in values.items()}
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
            unknown_key("gains." if not what else "", k, allowed or [*GAIN_NAMES, "gamma3", "…"], what)
        d[k] = number(f"gains.{k}", v)
    n = max(int(k[5:]) for k in d if k.startswith("gamma"))
    missing = [f"gamma{j}" for j in range(1, n + 1) if f"gamma{j}" not in d]
    if missing:
        raise ConfigError(f"gains.{missing[0]}: needed, since gamma{n} is given (one γ per link)")
    return Gains.from_dict(d)


def parse_pd_gains(values: dict[str, Any], base: PDGains = PAPER_PD) -> PDGains:
    d = base._asdict()
    for k, v in values.items():
        if k not in d:
            unknown_key("pd_gains.", k, list(d))
        d[k] = number(f"pd_gains.{k}", v)
    return PDGains(**d)
