"""The configuration reference: every key of the TOML schema with its type, default, unit, allowed values
and meaning, rendered as the Markdown page ``docs/reference/configuration.md``.

Every row comes from the schema (:mod:`jaxuw.config.schema`): the keys and their unit, meaning, allowed
values and type from the fields' entries of each table's parameter type (:data:`jaxuw.config.TYPES`) and
the gains' (:data:`jaxuw.config.params.GAIN_SPECS`), the defaults from ``Config()``; only each table's
one-line description is written here (:data:`TABLES`). ``tests/test_config_reference.py`` fails when
the committed page differs from :func:`reference_markdown`. Regenerate the page with::

    python -m jaxuw.config.reference docs/reference/configuration.md
"""

from __future__ import annotations

import dataclasses
import sys

from jaxuw.config.core import HOMES, TYPES, Config, to_dict
from jaxuw.config.params import GAIN_SPECS, PD_GAIN_SPECS
from jaxuw.config.schema import Spec, specs

#: What each table is, in the page's order.
TABLES = {
    "plant": "The arm: links, water and drag (docs/MODEL.md §1).",
    "plant.current": "The water current v_w(t): the paper's smooth step from 0.5 to 1.5 m/s near t = 34 s.",
    "task": "The tracking task and the evaluation window (docs/MODEL.md §2).",
    "controller": "The controller (docs/MODEL.md §3) and its sample rate (§7).",
    "actuators": "The joints' torque limits (digital loop, docs/MODEL.md §7).",
    "sensors": "Quantisation and noise of the sampled angles and velocities (digital loop).",
    "fitness": "The fitness: a term added to the paper's eq. 40, or a weighted objective in its place (docs/MODEL.md §8).",
    "sim": "The numerical integration (step sizes, methods, precision).",
    "gains": "The NN-DO gains that `jaxuw simulate` runs (default: the paper's GA gains).",
    "pd_gains": "The PD baseline's gains.",
    "ga": "The Gray-coded genetic algorithm (docs/MODEL.md §5).",
    "ga.genes.NAME": "An optional search range for the gain NAME (K1, K2, psi, gamma1 …, mu, B); one table per gain.",
    "evaluator": "How a batch is spread over the machine: changes the time, never a number.",
}

#: Keys of a table that are not fields of its parameter type (read by the loader).
TOML_ONLY = {
    ("task", "waypoints"): Spec(
        doc="CSV file of waypoints, columns `t, phi1 … phin`, relative to the TOML file",
        allowed="an existing CSV file",
    )
}


def entries(types: dict[str, type] | None = None) -> dict[tuple[str, str], Spec]:
    """Every (table, key) of the schema with its entry, in the page's order: the keys of each parameter
    type (``types``, default :data:`jaxuw.config.TYPES`), the file-only keys, the gains."""
    out = {}
    for table, cls in (TYPES if types is None else types).items():
        for name, spec in specs(cls).items():
            if spec.key:
                out[(spec.table or table, name)] = spec
            if (table, name) == ("task", "trajectory"):
                out.update(TOML_ONLY)
    out.update({("gains", k): s for k, s in GAIN_SPECS.items()})
    out.update({("pd_gains", k): s for k, s in PD_GAIN_SPECS.items()})
    return out


#: (table, key) -> (unit, meaning), as the page shows them.
DOCS = {k: (s.unit, s.doc) for k, s in entries().items()}


def schema_keys(types: dict[str, type] | None = None) -> set[tuple[str, str]]:
    """Every (table, key) the schema has."""
    return set(entries(types))


def _field_type(table: str, key: str, types) -> str:
    cls = types.get(table) or types.get(HOMES.get(table, ("",))[0])  # [fitness]: the task's fields
    if cls is not None and dataclasses.is_dataclass(cls):
        return {
            f.name: f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
            for f in dataclasses.fields(cls)
        }.get(key, "float")
    return "float"


def _type_text(table: str, key: str, spec: Spec, types) -> str:
    t = _field_type(table, key, types)
    if spec.parse is not None:
        return "table"
    if spec.choices is not None:
        return "string"
    if key == "waypoint_phi":
        return "list of lists of numbers"
    if key == "waypoints":
        return "string (file)"
    if t.startswith("Vec"):
        return "list of numbers, one per link"
    return {"float": "number", "int": "integer", "str": "string", "bool": "boolean"}.get(t.split(" |")[0], t)


def _default_text(defaults: dict, table: str, key: str, types) -> str:
    """The default as the file writes it: from ``Config()``'s dict, else the field's own default
    (``required`` for a field without one, ``absent`` for ``None``)."""
    if key == "gamma1":
        return f"`{defaults['gains']['gamma1']}`, `{defaults['gains']['gamma2']}`"
    d = defaults
    for part in table.split("."):
        d = d.get(part, {}) if isinstance(d, dict) else {}
    if key in d:
        v = d[key]
    else:
        field = {f.name: f for f in dataclasses.fields(types[table])}.get(key) if table in types else None
        if (
            field is not None
            and field.default is dataclasses.MISSING
            and field.default_factory is dataclasses.MISSING
        ):
            return "required"
        v = None if field is None or field.default is dataclasses.MISSING else field.default
    if v is None:
        return "absent"
    if isinstance(v, bool):
        v = str(v).lower()
    elif isinstance(v, str):
        v = f'"{v}"'
    return f"`{v}`"


def _allowed_text(spec: Spec, type_text: str) -> str:
    if spec.choices is not None:
        return ", ".join(f"`{c}`" for c in spec.choices)
    if spec.allowed:
        return spec.allowed
    return "`true`, `false`" if type_text == "boolean" else "finite"


def reference_markdown(types: dict[str, type] | None = None) -> str:
    """The configuration reference page (Markdown), of the parameter types ``types`` (default
    :data:`jaxuw.config.TYPES`)."""
    types = TYPES if types is None else types
    defaults = to_dict(Config())
    lines = [
        "# Configuration reference",
        "",
        "<!-- generated by `python -m jaxuw.config.reference docs/reference/configuration.md`; do not edit -->",
        "",
        "Every key of a configuration file (`jaxuw tune --config FILE`, `jaxuw simulate --config FILE`) and of",
        "`--set TABLE.KEY=VALUE`, by table. A key left out keeps its default, which is the paper's system;",
        "an unknown key, a wrong type or a value outside its range is one error line naming the key, exit",
        "code 2. `[actuators]`, `[sensors]` and `[fitness]` act only where their text says; a run directory's",
        "`config.toml` holds every key with the value the run used. The guide's",
        "[configuration page](../guide/configuration.md) shows whole files.",
        "",
    ]
    for table, what in TABLES.items():
        lines += [f"## `[{table}]`", "", what, "", "| key | type | default | unit | allowed | meaning |"]
        lines += ["|---|---|---|---|---|---|"]
        for (t, key), spec in entries(types).items():
            if t != table:
                continue
            type_text = _type_text(t, key, spec, types)
            row = [
                f"`{key}`",
                type_text,
                _default_text(defaults, t, key, types),
                spec.unit,
                _allowed_text(spec, type_text),
                spec.doc,
            ]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    text = reference_markdown()
    if not argv:
        sys.stdout.write(text)
        return 0
    with open(argv[0], "w", encoding="utf-8") as f:
        f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
