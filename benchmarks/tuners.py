"""GA vs random search vs CMA-ES vs gradient descent, at equal budgets of simulated chromosome-seconds.

    python benchmarks/tuners.py                          # 5 seeds, 2-s simulations, budgets 160 and 480 simulations
    python benchmarks/tuners.py --quick                  # 2 seeds, 0.5-s simulations, budgets 32 and 64
    python benchmarks/tuners.py --json benchmarks/tuners.json --plot benchmarks/tuners.png --markdown benchmarks/tuners.md
                                                         # the committed results

Every method runs ``--population`` candidates per iteration for ``budget / population``
iterations through ``jaxuw.opt.tuners.run`` (the code of ``jaxuw tune --method``); the best fitness
at the smaller budget is read off the same run's best-so-far curve (all four are anytime
methods). The budget counts forward simulations: the GA simulates fewer than P per generation
(its cache spares the elite and repeated children), so it is credited only with what it simulated
and gets extra generations until it has used the budget; the gradient method also runs a
backward pass per simulation, which shows in its wall time, not in its budget.
"""

import argparse
import time

import _common
import numpy as np

from jaxuw.config import from_dict
from jaxuw.opt import METHODS, tuners


def curve_at(history, budget):
    """Best fitness so far after at most ``budget`` simulations (inf if none fit)."""
    best = [r["best"] for r in history if r["simulations"] <= budget]
    return best[-1] if best else float("inf")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int)
    ap.add_argument("--population", type=int, default=16)
    ap.add_argument("--duration", type=float)
    ap.add_argument(
        "--budgets", type=int, nargs=2, metavar=("B1", "B2"), help="simulations (default 160 480)"
    )
    ap.add_argument("--methods", nargs="+", default=list(METHODS[:]))
    ap.add_argument("--json")
    ap.add_argument("--plot")
    ap.add_argument("--markdown")
    args = ap.parse_args()
    _common.use_devices(2)
    seeds = args.seeds or (2 if args.quick else 5)
    duration = args.duration or (0.5 if args.quick else 2.0)
    b1, b2 = args.budgets or ((32, 64) if args.quick else (160, 480))
    P = args.population
    base = {"task": {"duration": duration, "eval_window": duration / 2}}
    runs = []
    for method in args.methods:
        for seed in range(seeds):
            gens = -(-b2 // P)
            if method == "ga":
                gens = 4 * gens  # credited with its simulations only: cut at the budget below
            cfg = from_dict({**base, "ga": {"population": P, "generations": gens, "seed": seed}})
            t0 = time.perf_counter()
            res = tuners.run(cfg, method, max_simulations=b2 if method == "ga" else None)
            wall = time.perf_counter() - t0
            hist = [{"simulations": r["simulations"], "best": r["best"]} for r in res.history]
            row = {
                "method": method,
                "seed": seed,
                "best_b1": curve_at(hist, b1),
                "best_b2": curve_at(hist, b2),
                "compile_s": res.compile_s,
                "run_s": res.run_s,
                "wall_s": wall,
                "history": hist,
            }
            runs.append(row)
            print(
                f"{method:9s} seed {seed}: best@{b1} {row['best_b1']:.4g}  best@{b2} {row['best_b2']:.4g}  "
                f"compile {res.compile_s:.1f} s run {res.run_s:.1f} s",
                flush=True,
            )
    table = []
    for method in args.methods:
        rs = [r for r in runs if r["method"] == method]
        table.append(
            {
                "method": method,
                "median_b1": float(np.median([r["best_b1"] for r in rs])),
                "median_b2": float(np.median([r["best_b2"] for r in rs])),
                "min_b2": float(np.min([r["best_b2"] for r in rs])),
                "max_b2": float(np.max([r["best_b2"] for r in rs])),
                "median_run_s": float(np.median([r["run_s"] for r in rs])),
                "median_compile_s": float(np.median([r["compile_s"] for r in rs])),
            }
        )
    md = [
        f"Tuners at equal budgets ({seeds} seeds, population {P}, {duration:g}-s simulations, "
        f"budgets {b1} and {b2} simulations = {b1 * duration:g} and {b2 * duration:g} chromosome-seconds):",
        "",
        f"| method | median best @ {b1} | median best @ {b2} | range @ {b2} | median run (s) | compile (s) |",
        "|---|---|---|---|---|---|",
    ]
    for t in table:
        md.append(
            f"| {t['method']} | {t['median_b1']:.4g} | {t['median_b2']:.4g} | {t['min_b2']:.3g} – "
            f"{t['max_b2']:.3g} | {t['median_run_s']:.1f} | {t['median_compile_s']:.1f} |"
        )
    text = "\n".join(md) + "\n"
    print(text)
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write(text)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.5))
        grid = np.arange(P, b2 + 1, P // 2 or 1)
        for k, method in enumerate(args.methods):
            curves = np.array(
                [[curve_at(r["history"], b) for b in grid] for r in runs if r["method"] == method]
            )
            med = np.median(curves, axis=0)
            ax.semilogy(grid * duration, med, color=f"C{k}", label=method)
            ax.fill_between(
                grid * duration, curves.min(axis=0), curves.max(axis=0), color=f"C{k}", alpha=0.15
            )
        ax.set_xlabel("budget (simulated chromosome-seconds)")
        ax.set_ylabel("best fitness so far (median, min–max over seeds)")
        ax.legend()
        ax.grid(alpha=0.3)
        fig.savefig(args.plot, dpi=120, bbox_inches="tight")
        print(f"wrote {args.plot}")
    _common.write_json(
        args.json,
        {
            "table": table,
            "runs": runs,
            "budgets": [b1, b2],
            "duration": duration,
            "population": P,
            "seeds": seeds,
        },
    )


if __name__ == "__main__":
    main()
