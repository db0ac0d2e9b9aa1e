"""Digital-control study: do the gains the GA finds for the paper's continuous loop survive a real controller?

    python scripts/digital_study.py --out docs            # full study (minutes): writes docs/DIGITAL.md, docs/digital.png
    python scripts/digital_study.py --out /tmp/d --quick  # seconds-scale smoke run (the test suite's)

Two settings of the same problem (docs/MODEL.md §7):

* *ideal*: the paper's loop, a continuous-time controller with exact measurements and unlimited torque
  (jaxuw's default);
* *realistic*: the controller sampled at 1 kHz with a zero-order hold, torques limited to
  ``TAU_MAX``, angles from a 14-bit encoder (16384 counts per revolution) and velocity readings with
  white noise of ``VELOCITY_NOISE`` (module constants, justified in the report).

The GA tunes each setting with the same budget (the paper's 16 × 50), and every gain set (both tuned
ones, the paper's published GA and manual gains, and the PD baseline) is simulated under both settings.
A sweep of the control rate (no noise, no limits) shows where each gain set's discrete loop becomes
unstable. Every sentence of the report's conclusions is chosen by a condition on the measured numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

import jaxuw
from jaxuw.config import Config
from jaxuw.config.controller import Actuators, Sensors
from jaxuw.config.params import PAPER_GA, PAPER_MANUAL, PAPER_PD
from jaxuw.opt import tuners
from jaxuw.run import xla_setup
from jaxuw.run.io import atomic_write_text

#: N·m: about 40 % above the largest torque the ideal loop needs after its start-up transient (35.7 and
#: 12.1 N·m with the paper's GA gains, t > 1 s), so the limit bites in transients, not in steady tracking
TAU_MAX = (50.0, 20.0)
ENCODER_COUNTS = 16384  # a 14-bit encoder: q = 2π/16384 = 3.8e-4 rad, quantisation noise q/√12 = 1.1e-4 rad
#: rad/s: the encoder differentiated at 1 kHz has white noise of √2·(q/√12)/T_s ≈ 0.16 rad/s; a first-order
#: velocity filter of 50 Hz bandwidth passes √(2·50/1000) ≈ 0.32 of it
VELOCITY_NOISE = 0.05
RATE_HZ = 1000.0
SWEEP_HZ = (500.0, 1000.0, 2000.0, 5000.0, 10000.0)


def realistic(base: Config, rate_hz: float = RATE_HZ) -> Config:
    ctrl = dataclasses.replace(
        base.controller,
        rate_hz=rate_hz,
        actuators=Actuators(TAU_MAX),
        sensors=Sensors(velocity_noise=VELOCITY_NOISE, encoder_counts=ENCODER_COUNTS, seed=0),
    )
    return base.replace(controller=ctrl)


def sampled(base: Config, rate_hz: float) -> Config:
    """The ideal setting's controller sampled at ``rate_hz``: no limits, no noise."""
    return base.replace(controller=dataclasses.replace(base.controller, rate_hz=rate_hz))


def tune(cfg: Config, log):
    t0 = time.perf_counter()
    res = tuners.run(cfg, "ga")
    wall = time.perf_counter() - t0
    log(
        f"  tuned: fitness {res.best_fitness:.4g} in {wall:.1f} s, genes {tuple(int(v) for v in res.best_genes)}"
    )
    return res, wall


def measure(gains, cfg: Config):
    """One gain set under one setting: the window maxima, torque peak and RMS, the share of samples at the
    limit, divergence, fitness, and the trace."""
    res = jaxuw.simulate(gains, config=cfg, trace=True)
    m = res.metrics
    n = cfg.task.duration * cfg.controller.rate_hz if cfg.controller.sampled else 0
    at_limit = [v / n for v in m["samples_at_limit"]] if "samples_at_limit" in m and n else [0.0, 0.0]
    return dict(
        e1=m["max_abs_e1_window"],
        ft=m["max_abs_do_error_window"],
        peak=m["tau_peak"],
        rms=m["tau_rms"],
        at_limit=at_limit,
        diverged=m["diverged"],
        fitness=m["fitness"],
    ), res.trace


def _g(x, fmt=".3g"):
    return "inf" if not np.isfinite(x) else format(x, fmt)


def _gains_text(g) -> str:
    d = g.as_dict() if hasattr(g, "as_dict") else g._asdict()
    return ", ".join(f"{k} = {v:.4g}" for k, v in d.items())


def other_seeds(gains, cfg: Config, seeds=range(1, 6)):
    """(median, worst) fitness over other noise sequences: the tuned gains met one (``sensors.seed``)."""
    fits = []
    for seed in seeds:
        ctrl = dataclasses.replace(
            cfg.controller, sensors=dataclasses.replace(cfg.controller.sensors, seed=seed)
        )
        fits.append(jaxuw.simulate(gains, config=cfg.replace(controller=ctrl)).fitness)
    return float(np.median(fits)), float(np.max(fits))


def _row(name, setting, r):
    seeds = f"{_g(r['seeds'][0])} / {_g(r['seeds'][1])}" if "seeds" in r else ""
    if r["diverged"]:
        return f"| {name} | {setting} | diverged | | | | | | | | {seeds} |"
    return (
        f"| {name} | {setting} | {_g(r['e1'][0])} | {_g(r['e1'][1])} | {_g(r['ft'][0])} | {_g(r['ft'][1])} | "
        f"{_g(r['peak'][0])} / {_g(r['peak'][1])} | {_g(r['rms'][0])} / {_g(r['rms'][1])} | "
        f"{100 * r['at_limit'][0]:.1f} / {100 * r['at_limit'][1]:.1f} | {_g(r['fitness'])} | {seeds} |"
    )


def conclusions(table, sweep, tuned):
    """Sentences chosen by conditions on the measured numbers."""
    lines = []
    ideal_real = table[("ideal-tuned", "realistic")]
    real_real = table[("realistic-tuned", "realistic")]
    ideal_ideal = table[("ideal-tuned", "ideal")]
    if ideal_real["diverged"]:
        lines.append("The gains tuned for the ideal loop diverge under the realistic setting.")
    else:
        worse = max(ideal_real["e1"]) / max(ideal_ideal["e1"])
        lines.append(
            f"The gains tuned for the ideal loop track {worse:.3g}× worse under the realistic setting "
            f"(max|e1| {_g(max(ideal_ideal['e1']))} → {_g(max(ideal_real['e1']))} rad), with "
            f"{100 * max(ideal_real['at_limit']):.1f} % of the samples of one joint at its torque limit."
        )
    if not real_real["diverged"]:
        if ideal_real["diverged"] or real_real["fitness"] < ideal_real["fitness"]:
            lines.append(
                f"The gains tuned under the realistic setting do better there (fitness {_g(real_real['fitness'])} "
                f"against {_g(ideal_real['fitness'])})."
            )
        else:
            lines.append(
                "The gains tuned under the realistic setting do not beat the ideal-tuned ones there."
            )
    gi, gr = (np.asarray(tuned[k].best_genes) for k in ("ideal", "realistic"))
    corner = [n for n, v in zip(jaxuw.GAIN_NAMES, gi) if v >= 0.9 * 511]
    real_e1 = real_real["e1"]
    if not real_real["diverged"]:
        lines.append(
            f"Under the realistic setting the realistic-tuned gains track to max|e1| = {_g(real_e1[0])} / "
            f"{_g(real_e1[1])} rad, {real_e1[0] / 8.14e-4:.2g}× / {real_e1[1] / 8.24e-4:.2g}× the paper's "
            "reported 8.14e-4 / 8.24e-4 rad."
        )
        track = real_e1[0] + 2 * real_e1[1]
        low = [
            n for n, v in zip(jaxuw.GAIN_NAMES, np.asarray(tuned["realistic"].best_genes)) if v <= 0.1 * 511
        ]
        if sum(real_real["ft"]) > 10 * track:
            lines.append(
                f"Under noise the fitness is the DO error's (Σ max|f̃_T| = {_g(sum(real_real['ft']))} N·m "
                f"against Σ w max|e1| = {_g(track)} rad): f̃_T compares the observer's estimate with the "
                "disturbance computed from the true acceleration, and a noisy velocity reading moves the "
                "estimate by B times the noise"
                + (f"; the GA keeps {', '.join(low)} within the bottom 10 % of the box." if low else ".")
            )
    lines.append(
        f"Ideal-tuned genes {tuple(int(v) for v in gi)} ({len(corner)} of 7 within 10 % of the box's top: "
        f"{', '.join(corner) or 'none'}); realistic-tuned genes {tuple(int(v) for v in gr)}."
    )
    for name, rows in sweep.items():
        unstable = [r for r, v in rows.items() if v["diverged"] or not np.isfinite(v["fitness"])]
        chatter = [
            r for r, v in rows.items() if not v["diverged"] and max(v["ft"]) > 10 * max(rows[max(rows)]["ft"])
        ]
        stable = [r for r in rows if r not in unstable]
        text = f"{name}: "
        if unstable:
            text += f"diverges at {', '.join(f'{r / 1000:g}' for r in unstable)} kHz; "
        if chatter:
            text += (
                f"its DO error is more than 10× the {max(rows) / 1000:g}-kHz value at "
                f"{', '.join(f'{r / 1000:g}' for r in chatter)} kHz; "
            )
        if stable:
            text += f"stable from {min(stable) / 1000:g} kHz on in this sweep."
        lines.append(text.rstrip("; ") + ("" if text.endswith(".") else "."))
    return lines


def write_figure(path, traces, sweep):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for name, tr in traces.items():
        t, err = tr["t"], np.abs(tr["e1"]).max(axis=1)
        bad = ~np.isfinite(err) | (err > 1.0)
        label = name
        if bad.any():  # a diverged run: drawn up to its blow-up
            end = int(np.argmax(bad))
            label, t, err = f"{name} (diverged at t ≈ {t[end]:.2g} s)", t[:end], err[:end]
        edges = np.arange(0.0, t[-1] + 1.0, 1.0) if len(t) else np.zeros(1)
        peak = [
            err[(t >= lo) & (t < lo + 1.0)].max() if np.any((t >= lo) & (t < lo + 1.0)) else np.nan
            for lo in edges[:-1]
        ]
        a.step(edges[:-1], peak, where="post", lw=1.2, label=label)
    a.set_yscale("log")
    a.set_xlabel("t (s)")
    a.set_ylabel("max_j |e1,j| over each second (rad)")
    a.set_title(f"Realistic setting ({RATE_HZ / 1000:g} kHz, τ ≤ {TAU_MAX[0]:g} / {TAU_MAX[1]:g} N·m, noise)")
    a.legend(fontsize=8)
    for name, rows in sweep.items():
        rates = sorted(rows)
        vals = [max(rows[r]["e1"]) if not rows[r]["diverged"] else np.nan for r in rates]
        b.loglog(np.array(rates) / 1000, vals, "o-", label=name)
        for r in rates:
            if rows[r]["diverged"]:
                b.axvline(r / 1000, color="0.8", lw=0.5)
    b.set_xlabel("control rate (kHz)")
    b.set_ylabel("max|e1| over the window (rad)")
    b.set_title("Control rate sweep (no noise, no limits; missing = diverged)")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="folder for DIGITAL.md and digital.png")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="a 1-s scenario on a uniform 0.5-ms grid, a 6 × 3 GA: the test suite's small problem",
    )
    args = ap.parse_args(argv)
    xla_setup.configure()  # as the CLI: one device per core, one kernel per loop (before JAX starts)
    t0 = time.perf_counter()
    base = Config()
    if args.quick:  # tests/conftest.py's SMALL_CONFIG (3 generations): its programs are the suite's
        base = base.replace(
            task=dataclasses.replace(base.task, duration=1.0, eval_window=0.5),
            sim=dataclasses.replace(base.sim, policy="uniform", dt=5e-4),
            ga=dataclasses.replace(base.ga, population=6, generations=3),
            evaluator=dataclasses.replace(base.evaluator, adaptive_batch=False),  # one batch size
        )
    settings = {"ideal": base, "realistic": realistic(base)}
    log = print
    tuned, walls = {}, {}
    for name, cfg in settings.items():
        log(f"tuning the {name} setting ({cfg.ga.population} × {cfg.ga.generations})")
        tuned[name], walls[name] = tune(cfg, log)
    gain_sets = {
        "ideal-tuned": tuned["ideal"].best_gains,
        "realistic-tuned": tuned["realistic"].best_gains,
        "paper's GA gains": PAPER_GA,
        "paper's manual gains": PAPER_MANUAL,
        "PD (Kp = 70, Kv = 30)": PAPER_PD,
    }
    table, traces = {}, {}
    for gname, g in gain_sets.items():
        for sname, cfg in settings.items():
            table[(gname, sname)], tr = measure(g, cfg)
            if sname == "realistic":
                table[(gname, sname)]["seeds"] = other_seeds(g, cfg)
                if not gname.startswith("PD"):
                    traces[gname] = tr
    log("sweeping the control rate")
    sweep, rates = {}, SWEEP_HZ[1:3] if args.quick else SWEEP_HZ
    for gname in ("ideal-tuned", "realistic-tuned", "paper's GA gains"):
        sweep[gname] = {r: measure(gain_sets[gname], sampled(base, r))[0] for r in rates}
    os.makedirs(args.out, exist_ok=True)
    write_figure(os.path.join(args.out, "digital.png"), traces, sweep)
    wall = time.perf_counter() - t0

    lines = [
        "# Digital control: do the tuned gains survive a real controller?",
        "",
        f"Written by `python scripts/digital_study.py --out {args.out}`{' --quick' if args.quick else ''} "
        f"(jaxuw {jaxuw.__version__}; {wall:.0f} s on {os.cpu_count()} CPU core(s)). Scenario: the paper's, "
        f"{base.task.duration:g} s, window {base.task.eval_window:g} s; the GA with the paper's budget "
        f"({base.ga.population} × {base.ga.generations}, seed {base.ga.seed}) for each setting.",
        "",
        "## The two settings",
        "",
        "| setting | controller | torque limit | sensors |",
        "|---|---|---|---|",
        "| ideal | continuous time (the paper's) | none | exact φ, φ̇ |",
        f"| realistic | sampled at {RATE_HZ / 1000:g} kHz, zero-order hold, Euler updates of Ŵ and ê3 | "
        f"±{TAU_MAX[0]:g} / ±{TAU_MAX[1]:g} N·m | 14-bit encoder ({ENCODER_COUNTS} counts/rev), "
        f"velocity noise σ = {VELOCITY_NOISE:g} rad/s |",
        "",
        f"Why these numbers: the limits are about 40 % above the largest torque the ideal loop needs after its "
        f"start-up (35.7 / 12.1 N·m with the paper's GA gains after t = 1 s), so they bite in transients, not in "
        f"steady tracking. A 14-bit encoder's step is 2π/16384 = 3.8e-4 rad (quantisation noise 1.1e-4 rad). "
        f"Its angle differentiated at 1 kHz has white noise of √2·1.1e-4/1 ms ≈ 0.16 rad/s; a 50-Hz velocity "
        f"filter passes √(2·50/1000) ≈ 0.32 of it: {VELOCITY_NOISE:g} rad/s. The configuration is "
        "`examples/digital.toml`.",
        "",
        "## Tuned gains",
        "",
        "| tuned for | fitness there | gains | GA wall time |",
        "|---|---|---|---|",
        *[
            f"| {n} | {_g(tuned[n].best_fitness)} | {_gains_text(tuned[n].best_gains)} | {walls[n]:.1f} s |"
            for n in tuned
        ],
        "",
        "## Every gain set under both settings",
        "",
        "max|e1| and max|f̃_T| over the evaluation window (rad, N·m, joints 1 and 2), torque peak and RMS over "
        "the run (N·m), the share of control samples whose command reached the limit, and the eq.-40 fitness. "
        "Every candidate of a tuning run meets the same noise sequence (`sensors.seed` = 0: common random "
        "numbers, so that fitness differences are the gains'); the last column is the fitness under five other "
        "sequences (seeds 1–5, median / worst).",
        "",
        "| gains | setting | max\\|e1\\| 1 | max\\|e1\\| 2 | max\\|f̃\\| 1 | max\\|f̃\\| 2 | τ peak | τ RMS | % at limit | fitness | other seeds |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *[_row(g, s, r) for (g, s), r in table.items()],
        "",
        "## Control rate sweep",
        "",
        "Each gain set with its controller sampled at each rate, no noise and no torque limit: max|e1| and "
        "max|f̃_T| over the window (largest joint) and the torque peak.",
        "",
        "| gains | " + " | ".join(f"{r / 1000:g} kHz" for r in rates) + " |",
        "|---|" + "---|" * len(rates),
        *[
            "| "
            + name
            + " | "
            + " | ".join(
                "diverged"
                if v["diverged"]
                else f"{_g(max(v['e1']))} rad, {_g(max(v['ft']))} N·m, {_g(max(v['peak']))} N·m"
                for v in (rows[r] for r in rates)
            )
            + " |"
            for name, rows in sweep.items()
        ],
        "",
        "![tracking error under the realistic setting; control rate sweep](digital.png)",
        "",
        "## Conclusions",
        "",
        *[f"- {s}" for s in conclusions(table, sweep, tuned)],
        "",
    ]
    atomic_write_text(os.path.join(args.out, "DIGITAL.md"), "\n".join(lines))
    print(f"wrote {os.path.join(args.out, 'DIGITAL.md')} and digital.png in {wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
