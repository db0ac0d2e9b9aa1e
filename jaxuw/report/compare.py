"""``jaxuw compare`` and ``jaxuw plot``: the paper's comparison and figures from our own runs.

:func:`compare` simulates, on one scenario, the proposed controller with GA gains (the paper's
published ones, labelled ``paper-GA``, or those of a tune run's ``best.json``, labelled
``tuned (this run)``), the paper's manual gains and the PD baseline, and writes ``comparison.json``,
``comparison.md`` and the figures of docs/MODEL.md §6. :func:`plot_run` redraws a tune run's figures
without re-running the GA.
"""

from __future__ import annotations

import csv
import json
import os
from typing import Any

import numpy as np

from jaxuw._version import __version__
from jaxuw.config import Config, ConfigError, from_dict, parse_gains, to_dict
from jaxuw.config.params import PAPER_GA, PAPER_MANUAL, Gains, gain_names
from jaxuw.config.rules import describe_loop
from jaxuw.config.text import load_toml
from jaxuw.extras import require
from jaxuw.run.io import atomic_write_json, atomic_write_text, make_dirs
from jaxuw.sim.evaluator import PopulationEvaluator
from jaxuw.sim.simulate import simulate

#: The controllers' labels (rows, legends): the paper's published GA gains, and gains from a jaxuw run.
PAPER_GA_LABEL = "paper-GA"
TUNED_LABEL = "tuned (this run)"

PAPER_REPORTED = {
    "max_abs_e1_window": [8.14e-4, 8.24e-4],
    "tau_bound": [7.5, 1.5],
    "pd_ratio": "about twenty times",
}


def _waypoints(cfg):
    """(t, phi) of a waypoint task, for the figures; None for the paper's sine."""
    t = cfg.task
    return (t.waypoint_t, t.waypoint_phi) if t.trajectory == "waypoints" else None


def _plotting():
    """jaxuw.report.plotting, or one line naming the ``plots`` extra when matplotlib is missing."""

    require("matplotlib", "figures")
    from jaxuw.report import plotting

    return plotting


def load_best_gains(path: str, what: str = "--gains-file") -> Gains:
    """Gains from a tune run's ``best.json`` (or any JSON with a ``gains`` table by name)."""

    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
        table = data["gains"]
        missing = [k for k in gain_names(1) if k not in table]  # at least one γ
        if missing:
            raise ConfigError(f"{what}: {path!r}: gains table lacks {', '.join(missing)}")
        return parse_gains(table)
    except FileNotFoundError:
        raise ConfigError(f"{what}: no such file {path!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{what}: cannot read {path!r}: {getattr(exc, 'strerror', None) or exc}") from None
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(f"{what}: {path!r} holds no gains table ({type(exc).__name__}: {exc})") from None


def read_history(run_dir: str) -> list[dict[str, Any]] | None:
    path = os.path.join(run_dir, "history.csv")
    if not os.path.exists(path):
        return None
    with open(path) as fh:
        return list(csv.DictReader(fh))


def load_run_config(run_dir: str) -> Config:

    path = os.path.join(run_dir, "config.toml")
    if not os.path.exists(path):
        raise ConfigError(f"RUN_DIR: {run_dir!r} holds no jaxuw run (no config.toml)")
    return from_dict(load_toml(path, "RUN_DIR"))


def _row(name: str, res) -> dict[str, Any]:
    m = res.metrics
    return {
        "controller": name,
        "gains": res.to_json()["gains"],
        **{
            k: m[k]
            for k in (
                "max_abs_e1_window",
                "max_abs_do_error_window",
                "fitness",
                "diverged",
                "tau_peak",
                "tau_rms",
                "objectives",
            )
        },
    }


def comparison_markdown(rows: list[dict[str, Any]], cfg: Config) -> str:
    w = cfg.task.eval_window
    head = (
        "| controller | max\\|e1\\| link 1 (rad) | max\\|e1\\| link 2 (rad) | max\\|f̃_T\\| 1 (N·m) | "
        "max\\|f̃_T\\| 2 (N·m) | fitness | peak \\|τ1\\| | peak \\|τ2\\| | RMS τ1 | RMS τ2 |"
    )
    lines = [
        f"Scenario: {cfg.task.duration:g} s, {describe_loop(cfg)}, DO error `{cfg.controller.do_error}`; "
        f"maxima over the last {w:g} s, torques (N·m) over the whole run.",
        "",
        head,
        "|" + "---|" * 10,
    ]
    for r in rows:
        vals = [*r["max_abs_e1_window"], *r["max_abs_do_error_window"]]
        fit = "diverged" if r["diverged"] else f"{r['fitness']:.4g}"
        lines.append(
            f"| {r['controller']} | "
            + " | ".join(f"{v:.3e}" for v in vals)
            + f" | {fit} | "
            + " | ".join(f"{v:.3g}" for v in (*r["tau_peak"], *r["tau_rms"]))
            + " |"
        )
    terms = list(rows[0]["objectives"]) if rows else []
    lines += [
        "",
        f"Objective terms over the last {w:g} s (docs/MODEL.md §8), joint 1 / joint 2 …; `do_error` needs "
        "the true disturbance (simulation only):",
        "",
        "| controller | " + " | ".join(f"`{t}`" for t in terms) + " |",
        "|" + "---|" * (len(terms) + 1),
    ]
    for r in rows:
        cells = [" / ".join(f"{v:.3g}" for v in r["objectives"][t]) for t in terms]
        lines.append(f"| {r['controller']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def compare(
    config: Config | None = None,
    *,
    ga_gains: Gains | None = None,
    out: str | None = None,
    history=None,
    figures: bool = True,
) -> dict[str, Any]:
    """Simulate the GA gains, paper-manual and PD on ``config``'s scenario; write the comparison to
    ``out``. The GA gains are ``ga_gains``, labelled :data:`TUNED_LABEL`, or without them the paper's,
    labelled :data:`PAPER_GA_LABEL`.

    Returns ``{"rows": [...], "traces": {name: trace}, "files": [...]}``. Each row: controller, gains,
    max_abs_e1_window, max_abs_do_error_window, fitness, diverged, tau_peak, tau_rms, and every
    objective term by name (``objectives``, docs/MODEL.md §8).
    """

    cfg = config or Config()
    runs = {
        (TUNED_LABEL if ga_gains is not None else PAPER_GA_LABEL): simulate(
            PAPER_GA if ga_gains is None else ga_gains, config=cfg, trace=True
        ),
        "paper-manual": simulate(PAPER_MANUAL, config=cfg, trace=True),
        "PD": simulate(cfg.pd_gains, config=cfg, trace=True),
    }
    rows = [_row(k, v) for k, v in runs.items()]
    traces = {k: v.trace for k, v in runs.items()}
    files: list[str] = []
    if out is not None:
        make_dirs(out)
        atomic_write_json(
            os.path.join(out, "comparison.json"),
            {
                "rows": rows,
                "config": to_dict(cfg),
                "paper_reported": PAPER_REPORTED,
                "jaxuw_version": __version__,
            },
        )
        atomic_write_text(os.path.join(out, "comparison.md"), comparison_markdown(rows, cfg))
        files += [os.path.join(out, "comparison.json"), os.path.join(out, "comparison.md")]
        if figures:
            plotting = _plotting()

            files += plotting.all_figures(traces, out, history=history, waypoints=_waypoints(cfg))
    return {"rows": rows, "traces": traces, "files": files}


def scenario_stats(fitness: np.ndarray, diverged: np.ndarray) -> dict[str, Any]:
    """Median, mean, 90th percentile and worst fitness over a scenario set; a diverged scenario
    counts as +inf (so one divergence makes the worst case inf) and is counted. The q90 here is
    the value of an actual scenario (inverted CDF, defined with infinities); ``tune --aggregate
    q90`` interpolates linearly between the two nearest (:func:`jaxuw.sim.scenarios.aggregate`)."""
    f = np.where(np.asarray(diverged), np.inf, np.asarray(fitness, np.float64))
    fin = f[np.isfinite(f)]
    return {
        "median": float(np.median(f)),
        "mean": float(np.mean(f)),
        "q90": float(np.quantile(f, 0.9, method="inverted_cdf")),  # an actual scenario's value
        "worst": float(np.max(f)),
        "best": float(fin.min()) if len(fin) else float("inf"),
        "n_diverged": int(np.sum(~np.isfinite(f))),
        "n_scenarios": int(len(f)),
    }


def scenarios_markdown(rows: list[dict[str, Any]], cfg: Config, n: int, name: str = "") -> str:
    lines = [
        f"Held-out scenario set{f' `{name}`' if name else ''}: {n} scenarios, {cfg.task.duration:g}-s "
        f"simulations, {describe_loop(cfg)}, fitness eq. 40 over the last {cfg.task.eval_window:g} s.",
        "",
        "| controller | median | mean | q90 | worst | diverged |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        st = r["stats"]
        lines.append(
            f"| {r['controller']} | "
            + " | ".join(f"{st[k]:.4g}" for k in ("median", "mean", "q90", "worst"))
            + f" | {st['n_diverged']} / {n} |"
        )
    return "\n".join(lines) + "\n"


def compare_scenarios(
    config: Config | None,
    scenarios,
    controllers: dict[str, Gains],
    *,
    out: str | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Fitness distribution of NN-DO gain sets over a (held-out) scenario set, in one compiled
    population × scenarios call. Writes ``scenarios.json``, ``scenarios.md`` and the box plot.

    Returns ``{"rows": [{controller, gains, stats, fitness (S,), diverged (S,)}], "files": [...]}``.
    """

    cfg = config or Config()
    names = list(controllers)
    batch = Gains(
        *(
            np.stack([np.asarray(getattr(controllers[k], f), np.float64) for k in names])
            for f in Gains._fields
        )
    )
    res = PopulationEvaluator(cfg, len(names), scenarios=scenarios)(batch)
    rows = []
    for i, k in enumerate(names):
        fit, div = res["scenario_fitness"][i], res["scenario_diverged"][i]
        rows.append(
            {
                "controller": k,
                "gains": Gains.as_dict(controllers[k]),
                "stats": scenario_stats(fit, div),
                "fitness": [float(v) for v in fit],
                "diverged": [bool(v) for v in div],
            }
        )
    files: list[str] = []
    if out is not None:
        make_dirs(out)
        atomic_write_json(
            os.path.join(out, "scenarios.json"),
            {
                "rows": rows,
                "scenario_names": list(scenarios.names),
                "scenario_values": list(scenarios.values),
                "config": to_dict(cfg),
                "jaxuw_version": __version__,
            },
        )
        atomic_write_text(os.path.join(out, "scenarios.md"), scenarios_markdown(rows, cfg, scenarios.size))
        files += [os.path.join(out, "scenarios.json"), os.path.join(out, "scenarios.md")]
        if figures:
            plotting = _plotting()

            files += plotting.scenario_distribution(
                {r["controller"]: np.asarray(r["fitness"]) for r in rows},
                {r["controller"]: np.asarray(r["diverged"]) for r in rows},
                out,
            )
    return {"rows": rows, "files": files}


def plot_run(run_dir: str, out: str | None = None) -> list[str]:
    """Redraw a tune run's figures (convergence; trajectories of its best gains) into ``out``."""
    plotting = _plotting()

    cfg = load_run_config(run_dir)
    history = read_history(run_dir)
    gains = load_best_gains(os.path.join(run_dir, "best.json"), "RUN_DIR")
    out = out or os.path.join(run_dir, "figures")
    tr = simulate(gains, config=cfg, trace=True).trace
    files = plotting.convergence(history, out) if history else []
    files += plotting.tracking(tr, out, label=TUNED_LABEL, waypoints=_waypoints(cfg))
    files += plotting.disturbance(tr, out)
    files += plotting.torques({TUNED_LABEL: tr}, out, "fig11_torques", "Input torques (Fig. 11)")
    return files
