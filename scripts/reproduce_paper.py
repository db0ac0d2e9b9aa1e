"""Reproduce the paper end to end: tune with the paper's settings, compare, and write REPORT.md.

    python scripts/reproduce_paper.py --out runs/paper            # full: 16 × 50 GA, 60-s runs
    python scripts/reproduce_paper.py --out runs/paper --run DIR  # reuse a finished tune run
    python scripts/reproduce_paper.py --out runs/quick --quick    # seconds: tiny GA, 4-s runs

The report puts our numbers beside the paper's (max |e1| over the last 10 s of 8.14e-4 and
8.24e-4 rad, torques within 7.5 and 1.5 N·m, PD errors "about twenty times" larger, GA better than
manual) and explains each difference by sentences chosen by conditions on the measured numbers they cite,
with the calibration study's closest combination (docs/CALIBRATION.md) and the figures embedded.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

import jaxuw
from jaxuw.config import from_dict
from jaxuw.config.params import PAPER_PD
from jaxuw.report.compare import (
    TUNED_LABEL,
    compare,
    comparison_markdown,
    load_best_gains,
    load_run_config,
    read_history,
)
from jaxuw.run.io import atomic_write_text

PAPER = {"e1": (8.14e-4, 8.24e-4), "tau": (7.5, 1.5), "pd_ratio": 20.0}
#: What the captions of the figures whose y-range skips the start-up spike say about it.
STARTUP = "the torque axes fit t ≥ 1 s, past the start-up spike"


def peak_after(trace, t0):
    keep = trace["t"] >= t0
    return np.abs(trace["tau"][keep]).max(axis=0)


def gravity_peak(cfg, trace, t0):
    """max_t |G_j(φ(t))| over the recorded samples after t0: the gravity (minus buoyancy) torque."""
    import jax
    import jax.numpy as jnp

    from jaxuw.model.plant import gravity_vector
    from jaxuw.sim.simulate import as_arrays

    with jax.enable_x64(True):
        plant = as_arrays(cfg.plant, jnp.float64)
        keep = trace["t"] >= t0
        g = jax.vmap(lambda q: gravity_vector(plant, q))(jnp.asarray(trace["phi"][keep]))
        return np.abs(np.asarray(g)).max(axis=0)


def _pair(x, fmt=".3g"):
    return f"{x[0]:{fmt}} and {x[1]:{fmt}}"


def explanations(cfg, e1, e1_ratio, paper_ga, ratio, pd, tau_late, ga, man, fdis_late, grav_peak, dphi_d0):
    """Each sentence is chosen by a condition on the measured numbers it cites."""
    out = []
    pe1 = np.asarray(paper_ga.metrics["max_abs_e1_window"])
    paper_e1 = np.asarray(PAPER["e1"])
    if e1_ratio.max() < 1:
        word = "smaller than"
    elif e1_ratio.min() > 1:
        word = "larger than"
    else:
        word = "mixed against"
    s = (
        f"- **Tracking error.** With the gains tuned in this run max|e1| is {word} the paper's ({e1_ratio[0]:.2g}× and "
        f"{e1_ratio[1]:.2g}× the reported values)."
    )
    if (pe1 < paper_e1).all():
        s += (
            f" The paper's own GA gains also track better here ({_pair(pe1)} rad), so the gap is not in the "
            "gains but in the model or the numerics the paper used."
        )
    elif (pe1 > paper_e1).all():
        s += f" The paper's own GA gains track worse here ({_pair(pe1)} rad) than the paper reports."
    rel = abs(e1[0] - e1[1]) / max(e1)
    prel = abs(paper_e1[0] - paper_e1[1]) / paper_e1.max()
    if prel < 0.05 and rel > 0.5:
        s += (
            f" The paper's two errors differ by {100 * prel:.0f} % on two very different links, ours by "
            f"{100 * rel:.0f} %: equal errors point to a common floor (a solver tolerance, a sampling step) in "
            "the paper's simulation rather than to the dynamics."
        )
    out.append(s)
    pd_e1 = np.asarray(pd["max_abs_e1_window"])
    est = fdis_late / PAPER_PD.Kp
    s = (
        f"- **PD ratio.** PD leaves max|e1| = {_pair(pd_e1)} rad, the proposed controller {_pair(np.asarray(e1))}: "
        f"ratios {ratio[0]:.3g}× and {ratio[1]:.3g}× against the paper's {PAPER['pd_ratio']:g}."
    )
    if np.all((pd_e1 > est / 3) & (pd_e1 < est * 3)):
        s += (
            f" PD's error is of the order of the disturbance it leaves uncompensated, max|f_dis|/Kp = "
            f"{_pair(est)} rad (max|f_dis| = {_pair(fdis_late)} N·m once the current has stepped)."
        )
    if ratio.min() > 10 * PAPER["pd_ratio"]:
        s += (
            " The adaptive controller compensates that disturbance, so the ratio is set by how small its own "
            "error is; a ratio of twenty needs the proposed controller's error to be much larger than it is here."
        )
    out.append(s)
    s = (
        f"- **Torques.** After the first second the peaks are {_pair(tau_late)} N·m against the paper's bounds of "
        f"{PAPER['tau'][0]} and {PAPER['tau'][1]}."
    )
    over = tau_late > np.asarray(PAPER["tau"])
    if over.any():
        drag_dom = fdis_late > grav_peak
        if drag_dom.all():
            s += (
                f" The drag dominates them: max|f_dis| = {_pair(fdis_late)} N·m exceeds the gravity torque "
                f"max|G| = {_pair(grav_peak)} N·m on both joints."
            )
        elif not drag_dom.any():
            s += (
                f" Gravity dominates them: max|G| = {_pair(grav_peak)} N·m exceeds the drag torque "
                f"max|f_dis| = {_pair(fdis_late)} N·m on both joints."
            )
        else:
            s += f" Drag torque {_pair(fdis_late)} N·m, gravity torque {_pair(grav_peak)} N·m."
    if np.all(np.abs(grav_peak - np.asarray(PAPER["tau"])) < 0.25 * np.asarray(PAPER["tau"])):
        s += (
            f" The paper's bounds are within 25 % of the gravity torque alone ({_pair(grav_peak)} N·m): in its "
            "simulation the drag and inertial torques must have been small."
        )
    whole = np.asarray(ga["tau_peak"])
    if np.any(whole > 2 * tau_late) and np.any(np.abs(dphi_d0) > 0):
        s += (
            f" Including the start-up the peaks are {_pair(whole)} N·m: the run starts at rest while "
            f"φ̇_d(0) = ({dphi_d0[0]:.3g}, {dphi_d0[1]:.3g}) rad/s."
        )
    out.append(s)
    better = ga["fitness"] < man["fitness"]
    s = (
        f"- **GA vs manual.** Under the same fitness the gains tuned in this run score {ga['fitness']:.4g} and the manual "
        f"ones {man['fitness']:.4g}: the GA result is {'better' if better else 'not better'} (paper: better). The "
        f"paper's own GA gains score {paper_ga.fitness:.4g}"
    )
    s += (
        ", better than the manual ones, as in the paper."
        if paper_ga.fitness < man["fitness"]
        else ", not better than the manual ones here."
    )
    out.append(s)
    return out


PRESET = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples", "paper_calibrated.toml"
)


def calibrated_preset_rows(cfg):
    """Rows for examples/paper_calibrated.toml (the calibration's best), when it exists."""
    if not os.path.exists(PRESET):
        return []
    from jaxuw.config.text import load_toml

    pcfg = from_dict(load_toml(PRESET))
    pcfg = pcfg.replace(
        task=dataclasses.replace(pcfg.task, duration=cfg.task.duration, eval_window=cfg.task.eval_window)
    )
    r = jaxuw.simulate(jaxuw.PAPER_GA, config=pcfg, trace=True)
    e1, tau = r.metrics["max_abs_e1_window"], peak_after(r.trace, 1.0)
    return [
        f"| paper-GA gains, calibrated preset (`examples/paper_calibrated.toml`): max\\|e1\\| (rad); "
        f"peak \\|τ\\| after 1 s (N·m) | {PAPER['e1'][0]:.3g}, {PAPER['e1'][1]:.3g}; within {PAPER['tau'][0]}, "
        f"{PAPER['tau'][1]} | {e1[0]:.3g}, {e1[1]:.3g}; {tau[0]:.3g}, {tau[1]:.3g} |"
    ]


def load_calibration(path):
    """Rows of calibration.csv (written by scripts/calibrate_paper.py), or None."""
    import csv

    if not path or not os.path.exists(path):
        return None
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def calibration_lines(rows):
    if not rows:
        return []
    ok = [r for r in rows if r["distance"] != "inf"]
    if not ok:
        return [
            "- **Calibration.** In the calibration study (docs/CALIBRATION.md) no combination keeps the paper's "
            "GA gains better than its manual ones."
        ]
    best = min(ok, key=lambda r: float(r["distance"]))
    d = float(best["distance"])
    verdict = "within 2× of the paper on every fact" if d <= 2 else f"still {d:.0f}× off on its worst fact"
    return [
        f"- **Calibration.** Of {len(rows)} combinations of unstated choices (docs/CALIBRATION.md), the closest "
        f"to the paper — {best['solver']}, drag {best['drag']}, added mass {best['added_mass']}, inertia "
        f"{best['inertia']}, {best['gravity']} weight, φ̇(0) {best['dphi0']} — gives max|e1| "
        f"{float(best['e1_1']):.3g} / {float(best['e1_2']):.3g} rad, torque peaks {float(best['tau_1']):.3g} / "
        f"{float(best['tau_2']):.3g} N·m and PD ratios {float(best['pd_1']):.3g} / {float(best['pd_2']):.3g}: "
        f"{verdict}."
    ]


def report(out, cfg, rows, traces, run_dir, tune_wall, calibration=None):
    by = {r["controller"]: r for r in rows}
    ga, man, pd = by[TUNED_LABEL], by["paper-manual"], by["PD"]
    paper_ga = jaxuw.simulate(jaxuw.PAPER_GA, config=cfg)
    e1 = ga["max_abs_e1_window"]
    ratio = np.array(pd["max_abs_e1_window"]) / np.array(e1)
    tau_late = peak_after(traces[TUNED_LABEL], 1.0)
    tr = traces[TUNED_LABEL]
    late = tr["t"] >= min(40.0, 0.5 * cfg.task.duration)
    fdis_late = np.abs(tr["f_dis"][late]).max(axis=0)
    e1_ratio = np.array(e1) / np.array(PAPER["e1"])
    grav_peak = gravity_peak(cfg, tr, 1.0)
    a, w, p = (np.asarray(getattr(cfg.task, k), float) for k in ("amplitude", "frequency", "phase"))
    dphi_d0 = a * w * np.cos(p)
    dphi_d0 = np.where(np.abs(dphi_d0) < 1e-12, 0.0, dphi_d0)  # cos(π/2) is 6e-17, not 0
    lines = [
        "# Reproducing the paper with jaxuw",
        "",
        f"jaxuw {jaxuw.__version__}. Scenario: {cfg.task.duration:g} s, {cfg.sim.describe()}, "
        f"{cfg.sim.precision}, DO error `{cfg.controller.do_error}`. GA: population {cfg.ga.population}, "
        f"{cfg.ga.generations} generations, seed {cfg.ga.seed}"
        + (f", tune wall time {tune_wall:.0f} s" if tune_wall else "")
        + f" (run directory `{run_dir}`).",
        "",
        "## Our numbers beside the paper's",
        "",
        "| quantity | paper | jaxuw |",
        "|---|---|---|",
        f"| max\\|e1\\| link 1, last {cfg.task.eval_window:g} s, gains tuned in this run (rad) | {PAPER['e1'][0]:.3g} | {e1[0]:.3g} |",
        f"| max\\|e1\\| link 2, last {cfg.task.eval_window:g} s, gains tuned in this run (rad) | {PAPER['e1'][1]:.3g} | {e1[1]:.3g} |",
        f"| same with the paper's GA gains (rad) | {PAPER['e1'][0]:.3g}, {PAPER['e1'][1]:.3g} | "
        f"{paper_ga.metrics['max_abs_e1_window'][0]:.3g}, {paper_ga.metrics['max_abs_e1_window'][1]:.3g} |",
        f"| peak \\|τ1\\|, \\|τ2\\| after the first second (N·m) | within {PAPER['tau'][0]}, {PAPER['tau'][1]} | "
        f"{tau_late[0]:.3g}, {tau_late[1]:.3g} |",
        f"| peak \\|τ1\\|, \\|τ2\\| including the start-up transient (N·m) | — | "
        f"{ga['tau_peak'][0]:.3g}, {ga['tau_peak'][1]:.3g} |",
        f"| PD / proposed, max\\|e1\\| last {cfg.task.eval_window:g} s, per link | about {PAPER['pd_ratio']:.0f}× | "
        f"{ratio[0]:.0f}×, {ratio[1]:.0f}× |",
        f"| fitness (eq. 40): {TUNED_LABEL} / paper-GA / paper-manual | GA better than manual | "
        f"{ga['fitness']:.4g} / {paper_ga.fitness:.4g} / {man['fitness']:.4g} |",
        *calibrated_preset_rows(cfg),
        "",
        "## Comparison table",
        "",
        comparison_markdown(rows, cfg),
        "## Why the numbers differ",
        "",
        *explanations(
            cfg, e1, e1_ratio, paper_ga, ratio, pd, tau_late, ga, man, fdis_late, grav_peak, dphi_d0
        ),
        *calibration_lines(calibration),
        "",
        "## Figures",
        "",
    ]
    for stem, cap in [
        ("fig05_current", "Water current (Fig. 5)"),
        ("fig06_convergence", "GA convergence (Fig. 6)"),
        ("fig07_08_tracking", "Trajectories and tracking errors, gains tuned in this run (Figs. 7–8)"),
        (
            "fig09_10_disturbance",
            "Disturbance, its DO estimate and the DO error, gains tuned in this run (Figs. 9–10); " + STARTUP,
        ),
        ("fig11_torques", "Input torques, gains tuned in this run (Fig. 11); " + STARTUP),
        (
            "fig12_errors_ga_vs_manual",
            "Tracking errors, gains tuned in this run vs the paper's manual gains (Fig. 12)",
        ),
        (
            "fig14_torques_ga_vs_manual",
            "Input torques, gains tuned in this run vs the paper's manual gains (Fig. 14); " + STARTUP,
        ),
        (
            "fig15_16_pd_vs_proposed",
            "Tracking errors, PD vs the proposed controller with the gains tuned in this run (Figs. 15–16)",
        ),
    ]:
        if os.path.exists(os.path.join(out, stem + ".png")):
            lines += [f"![{cap}]({stem}.png)", "", f"*{cap}*", ""]
    atomic_write_text(os.path.join(out, "REPORT.md"), "\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--run", help="reuse this finished tune run instead of tuning")
    ap.add_argument("--quick", action="store_true", help="tiny settings (for tests and a first look)")
    ap.add_argument(
        "--calibration",
        default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "calibration.csv"),
        help="calibration.csv of scripts/calibrate_paper.py to cite (default: docs/calibration.csv)",
    )
    args = ap.parse_args(argv)
    tune_wall = None
    if args.run:
        run_dir = args.run
        cfg = load_run_config(run_dir)
        load_best_gains(os.path.join(run_dir, "best.json"), "--run")
    else:
        cfg = (
            from_dict(
                {
                    "task": {"duration": 4.0, "eval_window": 2.0},
                    "sim": {"policy": "uniform", "dt": 5e-4},
                    "ga": {"population": 4, "generations": 2},
                    "evaluator": {"adaptive_batch": False},  # one compiled batch size
                }
            )
            if args.quick
            else jaxuw.Config()
        )
        run_dir = os.path.join(args.out, "tune")
        t0 = time.perf_counter()
        jaxuw.tune(cfg, out=run_dir, progress=not args.quick)
        tune_wall = time.perf_counter() - t0
    gains = load_best_gains(os.path.join(run_dir, "best.json"))
    os.makedirs(args.out, exist_ok=True)
    res = compare(cfg, ga_gains=gains, out=args.out, history=read_history(run_dir))
    report(args.out, cfg, res["rows"], res["traces"], run_dir, tune_wall, load_calibration(args.calibration))
    print(f"wrote {os.path.join(args.out, 'REPORT.md')}")
    return 0


if __name__ == "__main__":
    from jaxuw.config import ConfigError

    try:
        sys.exit(main())
    except ConfigError as exc:
        print(f"reproduce_paper: error: {exc}", file=sys.stderr)
        sys.exit(2)
