"""The accuracy guard over the full scenario: the default step-size policy against a uniform dt/4 reference.

Same sample and rules as ``tests/test_accuracy.py`` (:func:`jaxuw.sim.conditioning.accuracy_guard`): the
paper's GA and manual gains, four high-gain corners, eight seeded random chromosomes and the default GA
run's best with each window step it has had (QSRK5, RK4, DP5: 17 members; the test leaves out the
QSRK5 one, see :func:`~jaxuw.opt.guard.guard_sample`); a member whose fitness spread under ±1e-12 rad changes of φ(0) exceeds the tolerance is
excluded. Prints a Markdown table (the one in docs/performance.md). Usage::

    python scripts/accuracy_guard.py [--duration 60] [--set sim.switch_margin=0.1 ...] [--json FILE]
"""

import argparse
import json
import sys
import time

from jaxuw.run import xla_setup

xla_setup.configure()  # the CLI's XLA options: one device per core, one kernel per loop

import jaxuw  # noqa: E402
from jaxuw.config import ConfigError, from_dict  # noqa: E402
from jaxuw.config.text import apply_set  # noqa: E402
from jaxuw.opt import ga as GA  # noqa: E402
from jaxuw.opt.guard import guard_sample  # noqa: E402
from jaxuw.sim.conditioning import accuracy_guard  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--tolerance", type=float, default=1e-3)
    ap.add_argument("--json")
    args = ap.parse_args()
    try:
        data = {"task": {"duration": args.duration}}
        for item in args.set:
            apply_set(data, item)
        cfg = from_dict(data)
    except ConfigError as exc:
        print(f"accuracy_guard: error: {exc}", file=sys.stderr)
        return 2
    names, genes = guard_sample(with_qsrk5_best=True)
    t0 = time.perf_counter()
    rows = accuracy_guard(GA.genes_to_gains(genes, jaxuw.GASettings()), cfg, tolerance=args.tolerance)
    wall = time.perf_counter() - t0
    s = cfg.sim
    print(
        f"{cfg.task.duration:g}-s scenario, {s.describe()}; "
        f"reference uniform {s.integrator} at {s.dt / 4:g} s; {wall:.0f} s wall\n"
    )
    print(
        "| member | genes | fitness (default) | fitness (reference) | rel. diff | spread (1e-12 rad) | verdict |"
    )
    print("|---|---|---|---|---|---|---|")
    for n, g, r in zip(names, genes, rows):
        verdict = "excluded (ill-conditioned)" if r["excluded"] else ("pass" if r["passes"] else "**FAIL**")
        print(
            f"| {n} | {' '.join(str(int(v)) for v in g)} | {r['fitness']:.7g} | {r['reference']:.7g} | "
            f"{r['rel_diff']:.1e} | {r['spread']:.1e} | {verdict} |"
        )
    excluded = sum(r["excluded"] for r in rows)
    ok = all(r["passes"] for r in rows) and excluded <= len(rows) // 4
    print(
        f"\n{excluded} of {len(rows)} excluded; max rel. diff of the rest "
        f"{max(r['rel_diff'] for r in rows if not r['excluded']):.1e}; guard {'passes' if ok else 'FAILS'}"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "names": names,
                    "genes": genes.tolist(),
                    "rows": rows,
                    "wall_s": wall,
                    "config": {
                        "duration": cfg.task.duration,
                        "sim": vars(s) if hasattr(s, "__dict__") else str(s),
                    },
                },
                fh,
                indent=2,
                default=str,
            )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
