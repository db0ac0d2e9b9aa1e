"""The configuration reference (docs/reference/configuration.md) documents every key of the schema."""

import dataclasses
import pathlib

import pytest

from jaxuw.config import Config, from_dict, to_dict
from jaxuw.config_doc import DOCS, TABLES, reference_markdown, schema_keys

PAGE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "reference" / "configuration.md"


def test_every_key_of_the_schema_is_documented():
    keys = schema_keys()
    missing = sorted(keys - set(DOCS))
    assert not missing, f"keys without an entry in jaxuw.config_doc.DOCS: {missing}"
    stale = sorted(set(DOCS) - keys)
    assert not stale, f"DOCS entries that are not keys of the schema: {stale}"
    assert {t for t, _ in DOCS} == set(TABLES)
    for (table, key), (_unit, meaning) in DOCS.items():
        assert meaning.strip(), f"[{table}] {key}: no meaning"


def test_a_new_field_fails_the_check(monkeypatch):
    """A field added to a parameter type without documentation is caught."""
    from jaxuw import config_doc
    from jaxuw.params import Plant

    extended = dataclasses.make_dataclass(
        "Plant", [("hull_colour", str, "yellow")], bases=(Plant,), frozen=True
    )
    types = config_doc._types()
    monkeypatch.setattr(config_doc, "_types", lambda: {**types, "plant": extended})
    assert ("plant", "hull_colour") in config_doc.schema_keys() - set(DOCS)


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
OPTIONAL = ("waypoints", "waypoint_t", "waypoint_phi", "phi0", "tau_max")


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
        "docs/reference/configuration.md is stale: run `python -m jaxuw.config_doc docs/reference/configuration.md`"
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
    from jaxuw.config_text import load_toml

    root = pathlib.Path(__file__).resolve().parent.parent
    data = {} if path is None else load_toml(str(root / path), "--config")
    data.setdefault("ga", {})["genes"] = {"B": {"low": 2.0, "high": 300.0, "scale": "log", "bits": 8}}
    cfg = from_dict(data)
    assert from_dict(to_dict(cfg)) == cfg
