"""Waypoint trajectories: the clamped cubic spline, its file format, the rollouts and the CLI."""

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import jaxuw
from jaxuw.config import ConfigError, from_dict
from jaxuw.config_text import load_toml, read_waypoints
from jaxuw.model.task import desired_trajectory, prepare
from jaxuw.params import PAPER_GA, Controller, Plant, SimSettings, Task
from jaxuw.sim.rollout import rollout_metrics
from jaxuw.sim.simulate import as_arrays
from tests.conftest import ROOT, run_cli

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
    text = jaxuw.config_text.dumps_toml(jaxuw.to_dict(cfg))  # a run's config.toml needs no CSV file
    assert "waypoint_phi" in text and "waypoints.csv" not in text
    (tmp_path / "copy.toml").write_text(text)
    assert from_dict(load_toml(str(tmp_path / "copy.toml"))) == cfg


@pytest.mark.parametrize(
    "body,needle",
    [
        (None, "no such file"),
        ("0, 0, 1\n1, x, 2\n", ":2: not a number: 'x'"),
        ("0, 0, 1\n2, 0, 2\n1, 0, 3\n", ":3: t must be strictly increasing"),
        ("t, phi1, phi2\n0, 0, 1\n1, 0\n", ":3: expected 3 columns"),
        ("0, 0, 1\n", "needs at least 2 waypoints"),
    ],
)
def test_bad_waypoint_files_are_one_line_with_the_line(tmp_path, body, needle):
    csv = tmp_path / "w.csv"
    if body is not None:
        csv.write_text(body)
    (tmp_path / "w.toml").write_text('[task]\nwaypoints = "w.csv"\neval_window = 0.5\n')
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace("…", ".")):
        from_dict(load_toml(str(tmp_path / "w.toml")))
    r = run_cli(["simulate", "--config", str(tmp_path / "w.toml")])
    assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_wrong_column_count_for_the_arm_and_missing_waypoints(tmp_path):
    (tmp_path / "w.csv").write_text("0, 0, 1, 2\n1, 0, 1, 2\n")
    with pytest.raises(ConfigError, match="task.waypoint_phi: each row needs 2 angles"):
        from_dict({"task": {"waypoints": str(tmp_path / "w.csv"), "eval_window": 0.5}})
    with pytest.raises(ConfigError, match="needs a waypoints file"):
        from_dict({"task": {"trajectory": "waypoints"}})
    assert read_waypoints(str(tmp_path / "w.csv"))[0] == (0.0, 1.0)


def test_tune_and_compare_on_the_example_waypoints(tmp_path):
    short = [
        "--config",
        EXAMPLE,
        "--dt",
        "0.0005",
        "--set",
        "sim.policy=uniform",
        "--duration",
        "2",
        "--set",
        "task.eval_window=1.0",
    ]
    out = tmp_path / "run"
    r = run_cli(
        [
            "tune",
            *short,
            "--population",
            "2",
            "--generations",
            "2",
            "--set",
            "ga.tournament=2",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert r.returncode == 0, r.stderr
    assert "waypoint_t" in (out / "config.toml").read_text()
    r = run_cli(["compare", "--gains-file", str(out / "best.json"), "--out", str(tmp_path / "cmp")])
    assert r.returncode == 0, r.stderr
    rows = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["rows"]
    assert all(np.isfinite(row["fitness"]) for row in rows[:2])
    assert (tmp_path / "cmp" / "fig07_08_tracking.png").stat().st_size > 1000
