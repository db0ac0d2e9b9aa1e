"""The files of examples/: every configuration and scenario set validates, and the "tune your own arm"
example runs end to end through the CLI (tune, then plot) at a tiny budget."""

import glob
import json
import os

import pytest

from jaxuw.config import from_dict, validate
from jaxuw.config.text import load_toml
from jaxuw.sim import scenarios
from tests.conftest import ROOT, cli

EXAMPLES = os.path.join(ROOT, "examples")
CONFIGS = sorted(glob.glob(os.path.join(EXAMPLES, "*.toml")))
SCENARIO_SETS = sorted(glob.glob(os.path.join(EXAMPLES, "scenarios", "*.toml")))
MY_ARM = os.path.join(EXAMPLES, "my_arm.toml")


def test_the_examples_are_there():
    names = {os.path.basename(p) for p in CONFIGS}
    assert {"my_arm.toml", "digital.toml", "waypoints.toml", "three_link.toml", "ten_seconds.toml"} <= names
    assert len(SCENARIO_SETS) >= 2
    listed = open(os.path.join(EXAMPLES, "README.md"), encoding="utf-8").read()
    for path in CONFIGS + SCENARIO_SETS:
        assert os.path.relpath(path, EXAMPLES) in listed, f"examples/README.md does not list {path}"


@pytest.mark.parametrize("path", CONFIGS, ids=os.path.basename)
def test_every_example_config_validates(path):
    cfg = from_dict(load_toml(path))
    validate(cfg)


@pytest.mark.parametrize("path", SCENARIO_SETS, ids=os.path.basename)
def test_every_example_scenario_set_builds(path):
    base = from_dict(load_toml(os.path.join(EXAMPLES, "ten_seconds.toml")))
    assert scenarios.load(path, base).size >= 2


def test_my_arm_is_another_arm_with_its_own_ranges_and_a_digital_loop():
    cfg = from_dict(load_toml(MY_ARM))
    default = from_dict({})
    assert cfg.plant.m_dry != default.plant.m_dry and cfg.plant.length != default.plant.length
    assert cfg.task.trajectory == "waypoints" and cfg.task.duration == 16.0  # the CSV's last time
    assert set(cfg.ga.genes) >= {"K1", "K2", "psi", "B"}
    assert cfg.controller.sampled and cfg.controller.rate_hz == 1000
    assert cfg.controller.actuators.tau_max == (15.0, 6.0)


@pytest.mark.slow
def test_my_arm_tunes_and_plots_through_the_cli(tmp_path):
    out = tmp_path / "my_arm"
    tiny = ["--duration", "1", "--set", "task.eval_window=0.5", "--population", "4", "--generations", "2"]
    tiny += ["--set", "evaluator.adaptive_batch=false"]  # one compiled batch size
    r = cli(["tune", "--config", MY_ARM, *tiny, "--no-progress", "--out", str(out)])
    assert r.returncode == 0, r.stderr
    best = json.loads((out / "best.json").read_text())
    assert best["fitness"] > 0 and set(best["gains"]) >= {"K1", "K2", "psi", "mu", "B"}
    assert best["loop"]["rate_hz"] == 1000  # the digital loop of the example was tuned
    r = cli(["plot", str(out)])
    assert r.returncode == 0, r.stderr
    for stem in ("fig06_convergence", "fig07_08_tracking", "fig11_torques"):
        assert (out / "figures" / f"{stem}.png").stat().st_size > 1000
