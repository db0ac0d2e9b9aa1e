"""Waypoint trajectories: the clamped cubic spline, its file format, the rollouts and the CLI."""

import dataclasses
import json
import os
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import jaxuw
from jaxuw.config import ConfigError, from_dict
from jaxuw.config.controller import Controller
from jaxuw.config.params import PAPER_GA, Plant, Task
from jaxuw.config.sim import SimSettings
from jaxuw.config.text import load_toml, read_waypoints
from jaxuw.model.task import desired_trajectory, prepare
from jaxuw.sim.rollout import rollout_metrics
from jaxuw.sim.simulate import as_arrays
from tests.conftest import ROOT, SMALL_ARGS, cli

EXAMPLE = os.path.join(ROOT, "examples", "waypoints.toml")


def waypoint_task(t, phi, **kw):
    return Task(trajectory="waypoints", waypoint_t=tuple(t), waypoint_phi=tuple(map(tuple, phi)), **kw)


def test_spline_equals_scipy_clamped_cubic_spline(rng):
    """φ_d, φ̇_d and φ̈_d equal SciPy's CubicSpline(bc_type="clamped") at random times, and the spline
    holds the last waypoint (at rest) after its time."""
    t = np.cumsum(rng.uniform(0.3, 2.0, 7)) - 0.3
    phi = rng.uniform(-2, 2, (7, 2))
    task = prepare(as_arrays(waypoint_task(t, phi, duration=float(t[-1]), eval_window=1.0), jnp.float64))
    cs = CubicSpline(t, phi, bc_type="clamped")
    f = jax.jit(lambda s: desired_trajectory(task, s))
    for s in np.concatenate([rng.uniform(t[0], t[-1], 30), t]):
        r = f(s)
        for k, a in enumerate((r.phi, r.dphi, r.ddphi)):
            np.testing.assert_allclose(a, cs(s, k), rtol=0, atol=1e-12)
    late = f(t[-1] + 1.0)
    np.testing.assert_allclose(late.phi, phi[-1], atol=1e-12)
    assert float(jnp.abs(late.dphi).max()) == 0.0 and float(jnp.abs(late.ddphi).max()) == 0.0


@pytest.mark.slow
def test_waypoint_rollouts_kernel_generic_and_a_batch_of_waypoint_sets(rng):
    """The fused kernel equals the generic step on a waypoint task, and a vmap over two tasks with
    different waypoint sets (same length) equals the single rollouts."""
    t = (0.0, 0.5, 1.2, 2.0)
    tasks = [
        waypoint_task(t, rng.uniform(-1, 1, (4, 2)) + [0, 1.5], duration=2.0, eval_window=1.0)
        for _ in range(2)
    ]
    g, plant = as_arrays(PAPER_GA, jnp.float64), as_arrays(Plant(), jnp.float64)
    ctrl, sim = Controller(), SimSettings(policy="uniform", dt=5e-4)
    run = jax.jit(lambda tk, sim: rollout_metrics(g, plant, tk, ctrl, sim), static_argnums=1)
    one = [run(as_arrays(tk, jnp.float64), sim) for tk in tasks]
    generic = run(as_arrays(tasks[0], jnp.float64), dataclasses.replace(sim, kernel="generic"))
    np.testing.assert_allclose(one[0].fitness, generic.fitness, rtol=1e-9)
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[as_arrays(tk, jnp.float64) for tk in tasks])
    both = jax.jit(jax.vmap(lambda tk: rollout_metrics(g, plant, tk, ctrl, sim)))(stacked)
    np.testing.assert_allclose(both.fitness, [o.fitness for o in one], rtol=1e-12)
    assert one[0].fitness != one[1].fitness


def test_toml_file_relative_path_duration_and_inline_round_trip(tmp_path):
    cfg = from_dict(load_toml(EXAMPLE))
    assert cfg.task.trajectory == "waypoints" and cfg.task.duration == 20.0 and len(cfg.task.waypoint_t) == 6
    text = jaxuw.config.text.dumps_toml(jaxuw.to_dict(cfg))  # a run's config.toml needs no CSV file
    assert "waypoint_phi" in text and "waypoints.csv" not in text
    (tmp_path / "copy.toml").write_text(text)
    assert from_dict(load_toml(str(tmp_path / "copy.toml"))) == cfg


BAD_FILES = [
    (None, "task.waypoints: no such file '{csv}'"),
    ("t, phi1\n0, 0\n1, 0.5\n", "{csv} line 1: missing column 'phi2' (header must be t, phi1, phi2)"),
    ("# t, phi1\n0, 0\n1, 0.5\n", "{csv} line 2: 2 cells, expected 3 (t, phi1, phi2)"),
    ("time, phi1, phi2\n0, 0, 1\n", "{csv} line 1: column 1 is 'time', expected 't' (header must be"),
    ("t, phi1, phi2\n0, 0, 1\n\n1, x, 2\n", "{csv} line 4: column 2 (phi1): not a number: 'x'"),
    ("0, 0, 1\n1, 0, \n", "{csv} line 2: column 3 (phi2): empty"),
    ("0, 0, 1\n1, nan, 2\n", "{csv} line 2: column 2 (phi1): must be a finite number (got 'nan')"),
    (
        "0, 0, 1\n2, 0, 2\n# a comment\n2, 0, 3\n",
        "{csv} line 4: column 1 (t): must be strictly increasing (t = 2 after t = 2 on line 2)",
    ),
    ("t, phi1, phi2\n0, 0, 1\n1, 0\n", "{csv} line 3: 2 cells, expected 3 (t, phi1, phi2)"),
    ("0, 0, 1\n1, 0, 1, 2\n", "{csv} line 2: 4 cells, expected 3 (t, phi1, phi2)"),
    ("0; 0; 1\n1; 0; 1\n", "{csv} line 1: no commas: the cells of a line are separated by commas"),
    ("", "{csv}: empty file: needs at least 2 waypoints, one line each of t, phi1, phi2"),
    ("t, phi1, phi2\n", "{csv}: no waypoints: needs at least 2 waypoints"),
    ("t, phi1, phi2\n0, 0, 1\n", "{csv} line 2: the only waypoint: the file needs at least 2"),
]


def _bad_file(tmp_path, body, needle):
    csv = tmp_path / "w.csv"
    if body is not None:
        csv.write_text(body)
    (tmp_path / "w.toml").write_text('[task]\nwaypoints = "w.csv"\neval_window = 0.5\n')
    return str(tmp_path / "w.toml"), needle.format(csv=csv)


@pytest.mark.parametrize("body,needle", BAD_FILES)
def test_bad_waypoint_files_are_one_line_with_the_file_and_line(tmp_path, body, needle):
    """Every malformed CSV is one ConfigError line naming the file, the line and the column at fault,
    not a configuration key."""
    toml, needle = _bad_file(tmp_path, body, needle)
    with pytest.raises(ConfigError, match=re.escape(needle)) as err:
        from_dict(load_toml(toml))
    assert "\n" not in str(err.value) and "task.waypoint_" not in str(err.value)


# BAD_FILES: no such file, missing column, not a number, t not increasing, short line, empty file
@pytest.mark.parametrize("case", [0, 1, 4, 7, 8, 11])
def test_bad_waypoint_files_exit_2_with_the_line_alone(tmp_path, case):
    """The CLI prints that one line (no traceback) and exits 2: a missing file or column, a cell that
    is not a number, a time not after the one before, a short line, an empty file."""
    toml, needle = _bad_file(tmp_path, *BAD_FILES[case])
    r = cli(["simulate", "--config", toml])
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "task.waypoint_" not in r.stderr, r.stderr


def test_waypoint_columns_follow_the_arm_and_missing_waypoints(tmp_path):
    """The CSV's angle columns are checked against the plant's number of links, whichever section
    comes first; without a plant (read_waypoints alone) the first line sets the width."""
    (tmp_path / "w.csv").write_text("0, 0, 1, 2\n1, 0, 1, 2\n")
    with pytest.raises(ConfigError, match=re.escape("w.csv line 1: 4 cells, expected 3 (t, phi1, phi2)")):
        from_dict({"task": {"waypoints": str(tmp_path / "w.csv"), "eval_window": 0.5}})
    task = {"waypoints": str(tmp_path / "w.csv"), "eval_window": 0.5}
    task |= {k: [0.0] * 3 for k in ("amplitude", "frequency", "phase", "offset", "dphi0")}
    plant = {"m_dry": [2.0, 0.85, 0.5], "length": [0.35, 0.31, 0.25], "radius": [0.1, 0.1, 0.08]}
    cfg = from_dict({"task": task, "plant": plant, "gains": {"gamma3": 0.05}})  # the task before the plant
    assert cfg.task.waypoint_phi == ((0.0, 1.0, 2.0), (0.0, 1.0, 2.0))
    with pytest.raises(ConfigError, match="needs a waypoints file"):
        from_dict({"task": {"trajectory": "waypoints"}})
    assert read_waypoints(str(tmp_path / "w.csv"))[0] == (0.0, 1.0)
    (tmp_path / "h.csv").write_text("\ufefft, phi1, phi2, phi3\n0, 0, 1, 2\n1, 0, 1, 2\n")  # a BOM, a header
    assert read_waypoints(str(tmp_path / "h.csv"))[1] == ((0.0, 1.0, 2.0), (0.0, 1.0, 2.0))
    with pytest.raises(
        ConfigError, match=re.escape("h.csv line 1: unexpected column 'phi3' for a 2-link arm")
    ):
        read_waypoints(str(tmp_path / "h.csv"), n_links=2)


@pytest.mark.slow
def test_tune_and_compare_on_the_example_waypoints(tmp_path):
    # the example's waypoints on the canonical GA and grid (its first second)
    out = tmp_path / "run"
    r = cli(["tune", "--config", EXAMPLE, *SMALL_ARGS, "--out", str(out)])
    assert r.returncode == 0, r.stderr
    assert "waypoint_t" in (out / "config.toml").read_text()
    r = cli(["compare", "--gains-file", str(out / "best.json"), "--out", str(tmp_path / "cmp")])
    assert r.returncode == 0, r.stderr
    rows = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["rows"]
    assert all(np.isfinite(row["fitness"]) for row in rows[:2])
    assert (tmp_path / "cmp" / "fig07_08_tracking.png").stat().st_size > 1000
