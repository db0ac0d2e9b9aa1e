"""The configuration reference (docs/reference/configuration.md) documents every key of the schema."""

import dataclasses
import pathlib

import jax
import pytest

from jaxuw.config import Config, from_dict, to_dict
from jaxuw.config.reference import DOCS, TABLES, reference_markdown, schema_keys

PAGE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "reference" / "configuration.md"


def test_every_key_of_the_schema_is_documented():
    keys = schema_keys()
    assert keys == set(DOCS)
    assert {t for t, _ in DOCS} == set(TABLES)
    for (table, key), (_unit, meaning) in DOCS.items():
        assert meaning.strip(), f"[{table}] {key}: no meaning"


def test_a_field_added_in_one_place_reaches_everything_derived_from_the_schema():
    """Adding a configuration field is one edit, its :func:`~jaxuw.config.schema.param` entry: from it
    follow the pytree registration (static or traced), the static fields, the fused step's role, the
    parsing and validation (choices and rule), the dict form and the reference page's row."""
    from jaxuw.config import TYPES, ConfigError, reference, schema
    from jaxuw.config.params import Plant

    @schema.register
    @dataclasses.dataclass(frozen=True)
    class HulledPlant(Plant):
        hull_colour: str = schema.param(
            "yellow",
            doc="colour of the hull",
            choices=("yellow", "red"),
            static=True,
            fused=schema.NOT_IN_THE_STEP,
        )
        hull_mass: float = schema.param(
            0.0, unit="kg", doc="mass of the hull", check=lambda v: v >= 0, allowed=">= 0 kg"
        )

    assert "hull_colour" in schema.static_fields(HulledPlant) and "hull_mass" not in schema.static_fields(
        HulledPlant
    )
    leaves, treedef = jax.tree_util.tree_flatten(HulledPlant(hull_mass=2.5))
    assert 2.5 in leaves and "red" not in leaves and "yellow" in str(treedef)
    assert schema.fused_roles(HulledPlant)["hull_colour"] == schema.NOT_IN_THE_STEP
    assert schema.fused_roles(HulledPlant)["hull_mass"] == schema.SUPPORTED
    base = Config(plant=HulledPlant())
    cfg = from_dict({"plant": {"hull_colour": "red", "hull_mass": 2.0}}, base=base)
    assert (cfg.plant.hull_colour, cfg.plant.hull_mass) == ("red", 2.0)
    assert to_dict(cfg)["plant"]["hull_colour"] == "red" and from_dict(to_dict(cfg), base=base) == cfg
    with pytest.raises(ConfigError, match=r"^plant.hull_colour: must be one of yellow, red \(got 'blue'\)$"):
        from_dict({"plant": {"hull_colour": "blue"}}, base=base)
    with pytest.raises(ConfigError, match=r"^plant.hull_mass: must be >= 0 kg \(got -1.0\)$"):
        from_dict({"plant": {"hull_mass": -1}}, base=base)
    page = reference.reference_markdown({**TYPES, "plant": HulledPlant})
    assert '| `hull_colour` | string | `"yellow"` |  | `yellow`, `red` | colour of the hull |' in page
    assert "| `hull_mass` | number | `0.0` | kg | >= 0 kg | mass of the hull |" in page
    assert ("plant", "hull_mass") in reference.schema_keys({**TYPES, "plant": HulledPlant})


def test_a_key_needs_its_meaning_and_a_rule_its_words():
    from jaxuw.config import schema

    with pytest.raises(ValueError, match="meaning"):
        schema.Spec()
    with pytest.raises(ValueError, match="allowed range in words"):
        schema.Spec(doc="x", check=lambda v: v > 0)


def test_every_written_key_is_in_the_schema():
    """What a run writes to config.toml is exactly the documented keys (for the default configuration)."""
    written = set()
    for table, values in to_dict(Config()).items():
        for key, v in values.items():
            if isinstance(v, dict):
                written |= {(f"{table}.{key}", k) for k in v}
            else:
                written.add((table, key))
    written = {("gains", "gamma1") if k == ("gains", "gamma2") else k for k in written}
    assert written <= schema_keys()


#: Keys without a default value (optional): the waypoint and sampled-loop tests load them.
OPTIONAL = ("waypoints", "waypoint_t", "waypoint_phi", "phi0", "tau_max", "weight_bound")


@pytest.mark.parametrize(
    "table,key", sorted(k for k in DOCS if k[0] != "ga.genes.NAME" and k[1] not in OPTIONAL)
)
def test_every_documented_key_is_accepted(table, key):
    """Each documented key, set to its default, loads (an unknown key would be a ConfigError)."""
    d = to_dict(Config())
    node = d
    for part in table.split("."):
        node = node[part]
    from_dict(
        {table.split(".")[0]: {key: node[key]}}
        if "." not in table
        else {"plant": {"current": {key: node[key]}}}
    )


def test_the_committed_page_is_current():
    text = reference_markdown()
    assert PAGE.read_text() == text, (
        "docs/reference/configuration.md is stale: run `python -m jaxuw.config.reference docs/reference/configuration.md`"
    )
    for table in TABLES:
        assert f"## `[{table}]`" in text


def test_the_guide_shows_the_defaults():
    """The configuration guide's annotated file is the default configuration, key for key."""
    import tomllib

    text = (PAGE.parents[1] / "guide" / "configuration.md").read_text()
    start = text.index("```toml") + len("```toml")
    block = tomllib.loads(text[start : text.index("```", start)])
    assert from_dict(block) == Config()
    assert set(to_dict(Config())) - set(block) <= {"actuators"}  # tau_max has no default: commented out


def test_a_config_is_validated_once_and_a_changed_copy_again():
    """:func:`jaxuw.config.from_dict` returns a Config marked valid, which the library's entry points
    (``validate``) take without checking it again; ``replace`` gives a new Config, checked afresh."""
    from jaxuw.config import ConfigError, is_validated, validate

    cfg = from_dict({"ga": {"population": 8}})
    assert is_validated(cfg) and not is_validated(Config())
    validate(cfg)
    bad = cfg.replace(task=dataclasses.replace(cfg.task, eval_window=2 * cfg.task.duration))
    assert not is_validated(bad)
    with pytest.raises(ConfigError, match="task.duration: must be >= task.eval_window"):
        validate(bad)
    assert not is_validated(bad)
    good = Config()
    validate(good)
    assert is_validated(good) and good == Config()  # the mark is no field: equality and to_dict ignore it
    assert to_dict(good) == to_dict(Config())
    ranged = from_dict({"ga": {"genes": {"K1": {"low": 1.0, "high": 10.0}}}})
    ranged.ga.genes["K1"] = dataclasses.replace(ranged.ga.genes["K1"], low=20.0)  # a dict: mutable
    assert not is_validated(ranged)
    with pytest.raises(ConfigError, match="ga.genes.K1: must have low < high"):
        validate(ranged)


@pytest.mark.parametrize(
    "path",
    [
        "examples/digital.toml",
        "examples/my_arm.toml",
        "examples/three_link.toml",
        "examples/waypoints.toml",
        None,
    ],
)
def test_a_config_rebuilt_from_its_dict_is_the_same(path):
    """The other processes of a multi-process ``jaxuw tune`` build their Config from process 0's
    ``to_dict``: the round trip gives the same Config."""
    from jaxuw.config.text import load_toml

    root = pathlib.Path(__file__).resolve().parent.parent
    data = {} if path is None else load_toml(str(root / path), "--config")
    data.setdefault("ga", {})["genes"] = {"B": {"low": 2.0, "high": 300.0, "scale": "log", "bits": 8}}
    cfg = from_dict(data)
    assert from_dict(to_dict(cfg)) == cfg
