"""Nominal vs robust GA tuning, judged on a held-out scenario set; and lumped vs strip-theory drag.

    python scripts/robust_study.py --out docs/robust            # the study (about 10 minutes on 2 cores)
    python scripts/robust_study.py --out /tmp/r --quick         # a 1-s, 3-generation smoke version

1. GA on the nominal scenario of ``examples/ten_seconds.toml`` (16 × 20, 10-s simulations).
2. GA on ``examples/scenarios/train.toml`` (16 scenarios, worst case), same settings.
3. paper-GA, paper-manual, the nominal and the robust gains on ``examples/scenarios/heldout.toml``
   (32 scenarios, another seed): median / worst fitness and divergences (``jaxuw compare --scenarios``).
4. Lumped vs strip-theory drag for the paper-GA gains on the paper's 60-s scenario: peak drag
   torque and the tracking error.

Writes ``REPORT.md`` (the tables), the runs and the held-out comparison into ``--out``.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    from jaxuw.run import xla_setup

    xla_setup.configure()  # the CLI's XLA options: one device per core, one kernel per loop
    import jax

    import jaxuw
    from jaxuw.config import ConfigError, from_dict
    from jaxuw.config.text import load_toml
    from jaxuw.report.compare import compare_scenarios, scenarios_markdown
    from jaxuw.sim import scenarios as S

    try:
        if os.path.exists(args.out) and os.listdir(args.out):
            raise ConfigError(f"--out: {args.out!r} is not empty")
        cfg = from_dict(load_toml(os.path.join(ROOT, "examples", "ten_seconds.toml")))
        if args.quick:
            cfg = from_dict(
                {
                    "task": {"duration": 1.0, "eval_window": 0.5},
                    "plant": {"current": {"step_time": 0.5}},
                    "ga": {"generations": 3},
                },
                base=cfg,
            )
        train = S.load(os.path.join(ROOT, "examples", "scenarios", "train.toml"), cfg)
        held = S.load(os.path.join(ROOT, "examples", "scenarios", "heldout.toml"), cfg)
    except ConfigError as exc:
        print(f"robust_study: error: {exc}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    lines = [
        "# Robust tuning study",
        "",
        f"Command: `python scripts/robust_study.py --out {args.out}{' --quick' if args.quick else ''}`; "
        f"{len(jax.local_devices())} host device(s), JAX {jax.__version__}.",
        "",
    ]

    runs = {}
    for name, sc in (("nominal", None), ("robust", train)):
        t0 = time.perf_counter()
        res = jaxuw.tune(cfg, out=os.path.join(args.out, name), scenarios=sc)
        runs[name] = res
        sims = res.n_evaluations * (sc.size if sc else 1)
        lines.append(
            f"- GA {name}: compile {res.compile_s:.1f} s, run {res.run_s:.1f} s "
            f"(wall {time.perf_counter() - t0:.1f} s), {res.n_evaluations} chromosomes simulated"
            f"{f' on {sc.size} scenarios = {sims} rollouts' if sc else ''}; best fitness "
            f"{res.best_fitness:.4g}{f' ({sc.aggregate} over the training set)' if sc else ''}; gains "
            + ", ".join(f"{k}={v:.4g}" for k, v in jaxuw.Gains.as_dict(res.best_gains).items())
        )
        print(lines[-1], flush=True)
    controllers = {
        "paper-GA": jaxuw.PAPER_GA,
        "paper-manual": jaxuw.PAPER_MANUAL,
        "GA nominal": runs["nominal"].best_gains,
        "GA robust": runs["robust"].best_gains,
    }
    t0 = time.perf_counter()
    cmp = compare_scenarios(cfg, held, controllers, out=os.path.join(args.out, "heldout"))
    lines += [
        "",
        f"Held-out evaluation ({time.perf_counter() - t0:.1f} s):",
        "",
        scenarios_markdown(cmp["rows"], cfg, held.size, "examples/scenarios/heldout.toml"),
    ]
    print(lines[-1], flush=True)

    # lumped vs strip drag, paper-GA gains, the paper's scenario
    base = {} if not args.quick else {"task": {"duration": 2.0, "eval_window": 1.0}}
    rows = []
    for model in ("lumped", "strip"):
        c = from_dict({**base, "plant": {"drag_model": model}})
        r = jaxuw.simulate(jaxuw.PAPER_GA, config=c, trace=True)
        w = r.trace["t"] >= c.task.duration - c.task.eval_window
        fd = np.abs(r.trace["f_dis"])
        rows.append(
            {
                "model": model,
                "f_dis_peak": fd.max(axis=0).tolist(),
                "f_dis_peak_window": fd[w].max(axis=0).tolist(),
                "max_abs_e1": r.metrics["max_abs_e1_window"],
                "fitness": r.fitness,
            }
        )
    a, b = rows
    lines += [
        "",
        "Lumped vs strip-theory drag, paper-GA gains, "
        f"{'the paper' if not args.quick else 'a short'}'s scenario "
        "(f_dis from the trace, sampled every 10 ms; errors over the fitness window):",
        "",
        "| drag model | peak \\|f_dis\\| 1 / 2 (N·m) | peak in window 1 / 2 | max\\|e1\\| 1 / 2 (rad) | fitness |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['f_dis_peak'][0]:.3g} / {r['f_dis_peak'][1]:.3g} | "
            f"{r['f_dis_peak_window'][0]:.3g} / {r['f_dis_peak_window'][1]:.3g} | "
            f"{r['max_abs_e1'][0]:.3e} / {r['max_abs_e1'][1]:.3e} | {r['fitness']:.5g} |"
        )
    rel = [(y - x) / x for x, y in zip(a["f_dis_peak_window"], b["f_dis_peak_window"])]
    rel_e = [(y - x) / x for x, y in zip(a["max_abs_e1"], b["max_abs_e1"])]
    lines += [
        "",
        f"Strip vs lumped: peak drag torque in the window {rel[0]:+.1%} / {rel[1]:+.1%}, "
        f"max tracking error {rel_e[0]:+.1%} / {rel_e[1]:+.1%} (joint 1 / 2).",
    ]
    text = "\n".join(lines) + "\n"
    with open(os.path.join(args.out, "REPORT.md"), "w") as fh:
        fh.write(text)
    with open(os.path.join(args.out, "strip_vs_lumped.json"), "w") as fh:
        json.dump(rows, fh, indent=2)
    print("\n".join(lines[-8:]))
    print(f"wrote {os.path.join(args.out, 'REPORT.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
