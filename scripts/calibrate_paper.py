"""Calibration study: which of the paper's unstated choices reproduce its reported numbers?

    python scripts/calibrate_paper.py --out docs            # full study (minutes): writes docs/CALIBRATION.md
    python scripts/calibrate_paper.py --out /tmp/c --quick  # seconds-scale smoke run (the test suite's)

The paper reports four facts (docs/MODEL.md §6): max|e1| over the last 10 s of 8.14e-4 and 8.24e-4 rad
with its GA gains; torques within 7.5 and 1.5 N·m; PD errors "about twenty times" the proposed
controller's; its GA gains better than the manual ones. jaxuw's plant equals Pinocchio's and its
rollouts equal a tight diffrax reference, so any gap comes from what the paper leaves open. Every
combination of these hypotheses is simulated (paper-GA gains, paper-manual gains, PD, 60 s):

* model (batched through one vmapped rollout per solver):
  drag          Morison drag as today (2Rl), scaled by 1/10 and 1/100, on the disc area πR² (and /10),
                or off (``plant.cd``, ``plant.drag_area``);
  added mass    in M (C_a = 1) or not (``plant.ca = 0``);
  inertia       link inertia ¼ m l² (eq. 30 as printed) or 1/12 m l² (``plant.inertia_factor``);
  gravity       dry weight m_r g (today) or net weight (m_r − ρV) g (``plant.net_weight``);
  φ̇(0)         at rest (today) or on the trajectory's velocity φ̇_d(0) (``task.dphi0``);
* solver: the converged default step-size policy (multirate, docs/MODEL.md §4.2), RK4 and Euler at coarse fixed
  steps, float32, and Dormand–Prince 5(4) with an ode45-like error control (max norm, I controller,
  safety 0.8) at ode45's default RelTol 1e-3 / AbsTol 1e-6 and tighter (diffrax, ``pip install
  diffrax``; skipped with a note when it is missing);
* the loop as a digital controller would run it (docs/MODEL.md §7): sampled at 0.5 and 1 kHz, and with
  the torque limited to the paper's reported 7.5 / 1.5 N·m at 1 and 10 kHz (could the paper's errors be
  those of a sampled, saturated loop?).

``--merge`` keeps the rows of ``OUT/calibration.csv`` of the solvers not run now (``--solvers``) and
writes the report of all of them: a new solver joins the study without rerunning the others.

Each combination's *distance* to the paper is the worst factor max(ours/paper, paper/ours) over the
six numbers (two errors, two torque peaks after ``--transient`` s, two PD ratios), and infinite when
the paper-GA gains are not better than the manual ones. Torque peaks are taken on 10-ms samples.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import itertools
import math
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxuw
from jaxuw.config import Config, from_dict, to_dict
from jaxuw.config.params import PAPER_GA, PAPER_MANUAL, PAPER_PD
from jaxuw.config.text import dumps_toml
from jaxuw.control.controller import rbf_centres
from jaxuw.run.io import atomic_write_text
from jaxuw.sim.closed_loop import closed_loop_derivative, initial_state
from jaxuw.sim.rollout import rollout_trace
from jaxuw.sim.simulate import as_arrays, dtype_of, precision_context

PAPER = {"e1": (8.14e-4, 8.24e-4), "tau": (7.5, 1.5), "pd_ratio": 20.0}

# --------------------------------------------------------------------------------------- hypotheses
#: drag hypotheses: name -> (C_d scale, drag_area)
DRAG = {
    "2Rl": (1.0, "projected"),
    "2Rl/10": (0.1, "projected"),
    "2Rl/100": (0.01, "projected"),
    "πR²": (1.0, "disc"),
    "πR²/10": (0.1, "disc"),
    "off": (0.0, "projected"),
}
ADDED_MASS = {"on": 1.0, "off": 0.0}
INERTIA = {"1/4": 0.25, "1/12": 1.0 / 12.0}
GRAVITY = {"dry": 0.0, "net": 1.0}
DPHI0 = {"rest": "rest", "desired": "desired"}
#: solver hypotheses: name -> ("fixed", SimSettings changes) or ("dopri5", (rtol, atol))
SOLVERS = {
    "RK4 converged": (
        "fixed",
        {"window_integrator": "rk4", "window_dt": 1e-4},
    ),  # the grid docs/calibration.csv used
    "RK4 1 ms": ("fixed", {"policy": "uniform", "dt": 1e-3}),
    "RK4 2 ms": ("fixed", {"policy": "uniform", "dt": 2e-3}),
    "Euler 0.5 ms": ("fixed", {"policy": "uniform", "dt": 5e-4, "integrator": "euler"}),
    "RK4 float32": ("fixed", {"precision": "float32", "window_integrator": "rk4", "window_dt": 1e-4}),
    "Dopri5 ode45 default (1e-3, 1e-6)": ("dopri5", (1e-3, 1e-6)),
    "Dopri5 (1e-4, 1e-7)": ("dopri5", (1e-4, 1e-7)),
    "Dopri5 (1e-5, 1e-8)": ("dopri5", (1e-5, 1e-8)),
    "Sampled 1 kHz": ("sampled", {"rate_hz": 1000.0}),
    "Sampled 500 Hz": ("sampled", {"rate_hz": 500.0}),
    "Sampled 1 kHz, τ ≤ 7.5/1.5 N·m": ("sampled", {"rate_hz": 1000.0, "tau_max": (7.5, 1.5)}),
    "Sampled 10 kHz, τ ≤ 7.5/1.5 N·m": ("sampled", {"rate_hz": 10000.0, "tau_max": (7.5, 1.5)}),
}
QUICK = dict(
    drag=("2Rl", "off"),
    added_mass=("on", "off"),
    inertia=("1/4",),
    gravity=("dry",),
    dphi0=("rest",),
    solvers=("RK4 converged", "Dopri5 ode45 default (1e-3, 1e-6)"),
)
AXES = ("drag", "added_mass", "inertia", "gravity", "dphi0")


def model_config(base: Config, h: dict) -> Config:
    """The configuration of one model hypothesis (a dict over AXES)."""
    scale, area = DRAG[h["drag"]]
    plant = dataclasses.replace(
        base.plant,
        cd=base.plant.cd * scale,
        drag_area=area,
        ca=ADDED_MASS[h["added_mass"]],
        inertia_factor=INERTIA[h["inertia"]],
        net_weight=GRAVITY[h["gravity"]],
    )
    task = base.task
    if h["dphi0"] == "desired":
        a, w, p = (np.asarray(getattr(task, k), float) for k in ("amplitude", "frequency", "phase"))
        task = dataclasses.replace(task, dphi0=tuple(float(v) for v in a * w * np.cos(p)))
    return base.replace(plant=plant, task=task)


# --------------------------------------------------------------------------------------- evaluation
def _facts_fixed(g, plant, task, ctrl, sim, t_transient):
    tr, m = rollout_trace(g, plant, task, ctrl, sim)
    late = (tr.t >= t_transient)[:, None]
    peak = jnp.max(jnp.where(late, jnp.abs(tr.signals.tau), 0.0), axis=0)
    return m.max_abs_e1, m.max_abs_ftilde, m.diverged, peak


def _max_norm(y):
    return jnp.max(jnp.stack([jnp.max(jnp.abs(leaf)) for leaf in jax.tree_util.tree_leaves(y)]))


def _facts_dopri5(g, plant, task, ctrl, tol, t_transient, duration, window):
    import diffrax

    x0 = initial_state(g, plant, task, ctrl)
    dtype = x0.phi.dtype
    centres = None if ctrl.kind == "pd" else jnp.asarray(rbf_centres(ctrl, x0.phi.shape[0]), dtype)

    def vf(t, y, args):
        return closed_loop_derivative(t, y, g, plant, task, ctrl, centres)[0]

    def signals(t, y, args):
        s = closed_loop_derivative(t, y, g, plant, task, ctrl, centres)[1]
        return s.e1, s.ftilde, s.tau

    t_win = duration - window
    coarse = np.arange(0.0, t_win, 0.01)
    fine = np.linspace(t_win, duration, int(round(window / 1e-3)) + 1)
    ts = jnp.asarray(np.concatenate([coarse, fine]), dtype)
    ctrl_ = diffrax.PIDController(
        rtol=tol[0],
        atol=tol[1],
        norm=_max_norm,
        pcoeff=0.0,
        icoeff=1.0,
        safety=0.8,
        factormin=0.1,
        factormax=5.0,
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vf),
        diffrax.Dopri5(),
        0.0,
        duration,
        None,
        x0,
        saveat=diffrax.SaveAt(ts=ts, fn=signals),
        stepsize_controller=ctrl_,
        max_steps=2_000_000,
        throw=False,
    )
    e1, ft, tau = sol.ys
    inwin = (ts >= t_win)[:, None]
    me1 = jnp.max(jnp.where(inwin, jnp.abs(e1), 0.0), axis=0)
    mft = jnp.max(jnp.where(inwin, jnp.abs(ft), 0.0), axis=0)
    peak = jnp.max(jnp.where((ts >= t_transient)[:, None], jnp.abs(tau), 0.0), axis=0)
    bad = (
        (sol.result != diffrax.RESULTS.successful) | ~jnp.all(jnp.isfinite(me1)) | ~jnp.all(jnp.isfinite(mft))
    )
    return me1, mft, bad, peak


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)


def evaluate_group(cfgs, solver, t_transient):
    """Facts of (paper-GA, paper-manual, PD) for every model config in ``cfgs`` (same static fields)."""
    kind, spec = SOLVERS[solver]
    base = cfgs[0]
    sim = dataclasses.replace(base.sim, **spec) if kind == "fixed" else base.sim
    if kind == "sampled":  # the controller sampled (and its torque limited): the sampled loop
        ctrl = dataclasses.replace(
            base.controller, rate_hz=spec["rate_hz"], actuators=jaxuw.Actuators(spec.get("tau_max"))
        )
        base = base.replace(controller=ctrl)
    sampled, kind = kind == "sampled", "fixed" if kind == "sampled" else kind
    if kind == "fixed":
        sim = dataclasses.replace(sim, record_every=max(1, int(round(0.01 / sim.dt))))
    dt = dtype_of(sim)
    out = {}
    with precision_context(sim):
        plants = _stack([as_arrays(c.plant, dt) for c in cfgs])
        tasks = _stack([as_arrays(c.task, dt) for c in cfgs])
        compiled = {}
        for name, gains, ctrl in (
            ("ga", PAPER_GA, base.controller),
            ("manual", PAPER_MANUAL, base.controller),
            ("pd", PAPER_PD, dataclasses.replace(base.controller, kind="pd")),
        ):
            g = as_arrays(gains, dt)
            if ctrl.kind not in compiled:
                if kind == "fixed":
                    one = lambda g, p, tk, ctrl=ctrl: _facts_fixed(g, p, tk, ctrl, sim, t_transient)  # noqa: E731
                else:
                    one = lambda g, p, tk, ctrl=ctrl: _facts_dopri5(  # noqa: E731
                        g, p, tk, ctrl, spec, t_transient, base.task.duration, base.task.eval_window
                    )
                compiled[ctrl.kind] = jax.jit(jax.vmap(one, in_axes=(None, 0, 0)))
            fn = compiled[ctrl.kind]
            me1, mft, bad, peak = (np.array(a, float) for a in fn(g, plants, tasks))
            if (
                kind == "fixed" and not sampled and sim.policy == "multirate" and bad.any()
            ):  # stability fallback
                ubad = np.flatnonzero(bad)
                usim = dataclasses.replace(sim, policy="uniform", record_every=100)
                sub = jax.jit(
                    jax.vmap(lambda p, tk, ctrl=ctrl: _facts_fixed(g, p, tk, ctrl, usim, t_transient))
                )
                r = [
                    np.array(a, float)
                    for a in sub(
                        jax.tree_util.tree_map(lambda a: a[ubad], plants),
                        jax.tree_util.tree_map(lambda a: a[ubad], tasks),
                    )
                ]
                me1[ubad], mft[ubad], bad[ubad], peak[ubad] = r
            fit = np.where(bad > 0, np.inf, me1[:, :-1].sum(1) + 2 * me1[:, -1] + mft.sum(1))
            out[name] = dict(e1=me1, ft=mft, bad=bad > 0, peak=peak, fitness=fit)
    return out


def score(f):
    """Six factors against the paper and the GA-better fact; distance = worst factor (inf if GA not better)."""
    e1, tau, pd_e1 = f["ga"]["e1"], f["ga"]["peak"], f["pd"]["e1"]
    ratio = pd_e1 / e1
    vals = {
        "e1_1": e1[0],
        "e1_2": e1[1],
        "tau_1": tau[0],
        "tau_2": tau[1],
        "pd_1": ratio[0],
        "pd_2": ratio[1],
    }
    ref = {
        "e1_1": PAPER["e1"][0],
        "e1_2": PAPER["e1"][1],
        "tau_1": PAPER["tau"][0],
        "tau_2": PAPER["tau"][1],
        "pd_1": PAPER["pd_ratio"],
        "pd_2": PAPER["pd_ratio"],
    }
    factors = {}
    for k, v in vals.items():
        factors[k] = max(v / ref[k], ref[k] / v) if np.isfinite(v) and v > 0 else math.inf
    ga_better = bool(f["ga"]["fitness"] < f["manual"]["fitness"])
    diverged = bool(f["ga"]["bad"] or f["manual"]["bad"] or f["pd"]["bad"])
    dist = math.inf if (not ga_better or diverged) else max(factors.values())
    mean = (
        math.exp(np.mean([math.log(x) for x in factors.values()]))
        if all(np.isfinite(list(factors.values())))
        else math.inf
    )
    return dict(
        vals,
        ga_fitness=float(f["ga"]["fitness"]),
        manual_fitness=float(f["manual"]["fitness"]),
        ga_better=ga_better,
        diverged=diverged,
        distance=dist,
        mean_factor=mean,
        worst_fact=max(factors, key=factors.get) if not diverged else "diverged",
        **{f"x_{k}": v for k, v in factors.items()},
    )


def run_study(base: Config, axes: dict, solvers, t_transient, log=print):
    hyps = [dict(zip(AXES, combo)) for combo in itertools.product(*(axes[a] for a in AXES))]
    rows, timing = [], {}
    have_diffrax = _have_diffrax()
    for solver in solvers:
        if SOLVERS[solver][0] == "dopri5" and not have_diffrax:
            log(f"  {solver}: skipped (diffrax is not installed: pip install diffrax)")
            continue
        t0 = time.perf_counter()
        groups = {}
        for h in hyps:
            groups.setdefault(DRAG[h["drag"]][1], []).append(h)
        for group in groups.values():
            facts = evaluate_group([model_config(base, h) for h in group], solver, t_transient)
            for i, h in enumerate(group):
                one = {k: {kk: vv[i] for kk, vv in v.items()} for k, v in facts.items()}
                rows.append(dict(solver=solver, **h, **score(one)))
        timing[solver] = time.perf_counter() - t0
        log(f"  {solver}: {len(hyps)} models in {timing[solver]:.1f} s")
    return rows, timing


def _have_diffrax():
    import importlib.util

    return importlib.util.find_spec("diffrax") is not None


# --------------------------------------------------------------------------------------- the report
def _g(x, fmt=".3g"):
    return "inf" if not np.isfinite(x) else format(x, fmt)


def _row_md(r):
    return (
        f"| {r['solver']} | {r['drag']} | {r['added_mass']} | {r['inertia']} | {r['gravity']} | {r['dphi0']} | "
        f"{_g(r['e1_1'])} | {_g(r['e1_2'])} | {_g(r['tau_1'])} | {_g(r['tau_2'])} | {_g(r['pd_1'])} | "
        f"{_g(r['pd_2'])} | {'yes' if r['ga_better'] else 'no'} | {_g(r['distance'], '.1f')} | "
        f"{FACT_NAMES.get(r['worst_fact'], r['worst_fact'])} |"
    )


HEADER = [
    "| solver | drag | added mass | inertia | gravity | φ̇(0) | e1 link 1 | e1 link 2 | τ1 peak | τ2 peak | "
    "PD ratio 1 | PD ratio 2 | GA better | distance | worst fact |",
    "|" + "---|" * 15,
]
FACT_NAMES = {
    "e1_1": "max|e1| link 1",
    "e1_2": "max|e1| link 2",
    "tau_1": "τ1 peak",
    "tau_2": "τ2 peak",
    "pd_1": "PD ratio link 1",
    "pd_2": "PD ratio link 2",
}


def conclusion(rows, within=2.0):
    """Plain sentences chosen by conditions on the measured rows."""
    ok = [r for r in rows if np.isfinite(r["distance"])]
    best = min(ok, key=lambda r: (r["distance"], r["mean_factor"])) if ok else None
    lines = []
    if best is None:
        return None, [
            "No combination keeps the paper-GA gains better than the manual ones without diverging."
        ]
    hit = [r for r in ok if r["distance"] <= within]
    if hit:
        lines.append(
            f"{len(hit)} combination(s) land within {within:g}× of the paper on every fact; the best is "
            f"{_describe(best)} (worst factor {best['distance']:.2f})."
        )
    else:
        lines.append(
            f"No combination lands within {within:g}× of the paper on every fact. The closest is "
            f"{_describe(best)}: worst factor {best['distance']:.1f} ({FACT_NAMES[best['worst_fact']]})."
        )
        refs = {
            "e1_1": PAPER["e1"][0],
            "e1_2": PAPER["e1"][1],
            "tau_1": PAPER["tau"][0],
            "tau_2": PAPER["tau"][1],
            "pd_1": PAPER["pd_ratio"],
            "pd_2": PAPER["pd_ratio"],
        }
        for k, name in FACT_NAMES.items():
            reach = min(r[f"x_{k}"] for r in ok)
            if reach <= within:
                continue
            lo, hi = min(r[k] for r in ok), max(r[k] for r in ok)
            why = ""
            if k.startswith("pd") and lo > refs[k]:
                why = (
                    " The adaptive controller out-tracks PD by far more under every model here, so the paper's "
                    "ratio would also need an error floor common to both controllers, which no hypothesis gives."
                )
            elif k.startswith("e1") and hi < refs[k]:
                why = " Every combination tracks better than the paper reports."
            lines.append(
                f"- {name}: no combination comes within {within:g}× (closest factor {reach:.1f}; ours range "
                f"{lo:.3g} … {hi:.3g} against the paper's {refs[k]:g}).{why}"
            )
        both_e1 = [r for r in ok if r["x_e1_1"] <= within and r["x_e1_2"] <= within]
        both_tau = [r for r in ok if r["x_tau_1"] <= within and r["x_tau_2"] <= within]
        if both_e1:
            b = min(both_e1, key=lambda r: r["distance"])
            lines.append(
                f"- Both errors within {within:g}× needs {_describe(b)}; there the worst fact is "
                f"{FACT_NAMES[b['worst_fact']]} (factor {b['distance']:.1f})."
            )
        if both_tau:
            b = min(both_tau, key=lambda r: r["distance"])
            lines.append(
                f"- Both torque peaks within {within:g}× needs {_describe(b)}; there the worst fact is "
                f"{FACT_NAMES[b['worst_fact']]} (factor {b['distance']:.1f})."
            )
        n_worse = sum(1 for r in rows if not r["ga_better"])
        if n_worse:
            lines.append(
                f"- In {n_worse} of {len(rows)} combinations the paper's GA gains are not better than its "
                "manual ones (distance infinite)."
            )
    return best, lines


def _describe(r):
    return (
        f"{r['solver']}, drag {r['drag']}, added mass {r['added_mass']}, inertia {r['inertia']}, "
        f"{r['gravity']} weight, φ̇(0) {r['dphi0']}"
    )


def write_report(out, rows, timing, base, axes, solvers, t_transient, quick, wall):
    os.makedirs(out, exist_ok=True)
    ordered = sorted(rows, key=lambda r: (r["distance"], r["mean_factor"]))
    best, concl = conclusion(rows)
    ref = next(
        (
            r
            for r in rows
            if r["solver"] == "RK4 converged"
            and r["drag"] == "2Rl"
            and r["added_mass"] == "on"
            and r["inertia"] == "1/4"
            and r["gravity"] == "dry"
            and r["dphi0"] == "rest"
        ),
        None,
    )
    lines = [
        "# Calibration: which unstated choices reproduce the paper's numbers?",
        "",
        f"Written by `python scripts/calibrate_paper.py --out {out}{' --quick' if quick else ''}` (jaxuw "
        f"{jaxuw.__version__}; {len(rows)} combinations in {wall:.0f} s of solver time on {os.cpu_count()} CPU "
        f"core(s)). "
        f"Scenario: {base.task.duration:g} s, evaluation window {base.task.eval_window:g} s, torque peaks after "
        f"t = {t_transient:g} s on 10-ms samples; gains: paper-GA, paper-manual and PD (Kp = 70, Kv = 30).",
        ""
        if not quick
        else "\n*Quick mode: a short scenario and a few hypotheses — a smoke test, not the study.*\n",
        "The paper's facts: max|e1| over the last 10 s = 8.14e-4 / 8.24e-4 rad (links 1 / 2) with its GA gains; "
        "torques within 7.5 / 1.5 N·m; PD errors about 20× the proposed controller's; the GA gains better than "
        "the manual ones (eq.-40 fitness). *Distance* = the worst factor max(ours/paper, paper/ours) over the six "
        "numbers; infinite when the GA gains are not better or a run diverged.",
        "",
        "## Hypotheses",
        "",
        "| axis | values | setting |",
        "|---|---|---|",
        f"| drag | {', '.join(axes['drag'])} | `plant.cd` scaled, `plant.drag_area` (2Rl projected, πR² disc) |",
        f"| added mass | {', '.join(axes['added_mass'])} | `plant.ca` = 1 / 0 |",
        f"| link inertia | {', '.join(axes['inertia'])} | `plant.inertia_factor` (× m l²) |",
        f"| gravity | {', '.join(axes['gravity'])} | `plant.net_weight` = 0 (m_r g) / 1 ((m_r − ρV) g) |",
        f"| φ̇(0) | {', '.join(axes['dphi0'])} | `task.dphi0` = 0 / φ̇_d(0) |",
        f"| solver | {'; '.join(solvers)} | `sim.*`; Dopri5: diffrax with an ode45-like controller; Sampled: "
        "`controller.rate_hz`, `actuators.tau_max` (docs/MODEL.md §7) |",
        "",
        "Time per solver (all models, three controllers): "
        + ", ".join(f"{k} {v:.0f} s" for k, v in timing.items())
        + ".",
        "",
        "## Conclusion",
        "",
        *concl,
        "",
    ]
    if ref:
        lines += ["## jaxuw's defaults", "", *HEADER, _row_md(ref), ""]
    per_solver = [
        min((r for r in ordered if r["solver"] == sv), key=lambda r: (r["distance"], r["mean_factor"]))
        for sv in solvers
        if any(r["solver"] == sv for r in rows)
    ]
    lines += ["## Closest combination per solver", "", *HEADER, *[_row_md(r) for r in per_solver], ""]
    lines += [
        "## Best combinations",
        "",
        *HEADER,
        *[_row_md(r) for r in ordered[:15]],
        "",
        "## Every combination",
        "",
        "Sorted by distance (also in `calibration.csv`).",
        "",
        *HEADER,
        *[_row_md(r) for r in ordered],
        "",
    ]
    atomic_write_text(os.path.join(out, "CALIBRATION.md"), "\n".join(lines))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(ordered)
    atomic_write_text(os.path.join(out, "calibration.csv"), buf.getvalue())
    return best


def read_rows(out, exclude=()):
    """The rows of ``out/calibration.csv`` (numbers as numbers) of the solvers not in ``exclude``, and
    their times from ``out/CALIBRATION.md``'s "Time per solver" line."""
    import re

    with open(os.path.join(out, "calibration.csv"), newline="") as fh:
        raw = [r for r in csv.DictReader(fh) if r["solver"] not in exclude]
    text_fields = {"solver", *AXES, "worst_fact"}
    rows = [
        {
            k: (v if k in text_fields else v == "True" if v in ("True", "False") else float(v))
            for k, v in r.items()
        }
        for r in raw
    ]
    timing = {}
    with open(os.path.join(out, "CALIBRATION.md"), encoding="utf-8") as fh:
        line = next((ln for ln in fh if ln.startswith("Time per solver")), "")
    for name, secs in re.findall(r"(?:^|, )(.+?) (\d+) s", line.split("): ", 1)[-1]):
        if name not in exclude and any(r["solver"] == name for r in rows):
            timing[name] = float(secs)
    return rows, timing


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="folder for CALIBRATION.md and calibration.csv")
    ap.add_argument(
        "--quick", action="store_true", help="2-s scenario, a few hypotheses (for the test suite)"
    )
    ap.add_argument("--transient", type=float, default=1.0, help="torque peaks are taken after this time (s)")
    ap.add_argument("--solvers", help="semicolon-separated subset of: " + "; ".join(SOLVERS))
    ap.add_argument(
        "--merge",
        action="store_true",
        help="keep OUT/calibration.csv's rows of the other solvers "
        '(with --solvers "": rewrite the report from them alone)',
    )
    args = ap.parse_args(argv)
    if args.quick:
        base = from_dict(
            {"task": {"duration": 2.0, "eval_window": 1.0}, "evaluator": {"adaptive_batch": False}}
        )  # one compiled batch size per GA
        axes = {a: QUICK[a] for a in AXES}
        solvers = QUICK["solvers"]
    else:
        base = Config()
        axes = {
            "drag": tuple(DRAG),
            "added_mass": tuple(ADDED_MASS),
            "inertia": tuple(INERTIA),
            "gravity": tuple(GRAVITY),
            "dphi0": tuple(DPHI0),
        }
        solvers = tuple(SOLVERS)
    if args.solvers is not None:  # "" with --merge: no solver now, the report rewritten from calibration.csv
        solvers = tuple(s.strip() for s in args.solvers.split(";") if s.strip())
        unknown = [s for s in solvers if s not in SOLVERS]
        if unknown:
            print(
                f"calibrate_paper: error: --solvers: unknown {unknown[0]!r} (allowed: {'; '.join(SOLVERS)})",
                file=sys.stderr,
            )
            return 2
    if not 0 <= args.transient < base.task.duration:
        print(
            f"calibrate_paper: error: --transient: must be in [0, {base.task.duration:g}) s", file=sys.stderr
        )
        return 2
    rows, timing = run_study(base, axes, solvers, args.transient)
    if args.merge:
        kept, kept_timing = read_rows(args.out, exclude=solvers)
        rows, timing = kept + rows, {**kept_timing, **timing}
        solvers = tuple(dict.fromkeys([*kept_timing, *(r["solver"] for r in kept), *solvers]))
    best = write_report(
        args.out, rows, timing, base, axes, solvers, args.transient, args.quick, sum(timing.values())
    )
    print(f"wrote {os.path.join(args.out, 'CALIBRATION.md')} ({len(rows)} combinations)")
    if (
        best is not None
        and best["distance"] <= 2.0
        and not args.quick
        and SOLVERS[best["solver"]][0] == "fixed"
    ):
        cfg = model_config(base, {a: best[a] for a in AXES})
        cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, **SOLVERS[best["solver"]][1]))
        path = os.path.join(
            os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples", "paper_calibrated.toml"
        )
        atomic_write_text(
            path, "# written by scripts/calibrate_paper.py: its best combination\n" + dumps_toml(to_dict(cfg))
        )
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
