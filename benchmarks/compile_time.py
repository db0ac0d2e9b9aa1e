"""This checkout against another git revision: the time to trace, lower and compile a population's
metrics program and a single rollout's trace program, which is most of a cold test suite's time and
the cold part of a tune or a simulation.

    python benchmarks/compile_time.py [--baseline REV] [--rounds 3] [--json FILE]

``--baseline`` (default ``HEAD``) is checked out into a temporary git worktree. Each round starts one
fresh process per tree, alternating, so that the machine's drift hits both alike; each process gives
itself the CLI's XLA options (two host devices) and, for each configuration below, traces and lowers
``jit(vmap(rollout_metrics))`` of 4 gain sets (and ``jit(rollout_trace)`` of one, as ``jaxuw simulate``
runs it: the ``… trace`` rows), then compiles it (no compile cache), and runs it once to compare the
fitness bits of the two trees:

* ``canonical``: the test suite's small problem (a 1-s task on the uniform 0.5-ms RK4 grid);
* ``multirate``: the default grid (SRK4 2.5 ms, then QSRK5 0.5 ms) on a 4-s task;
* ``digital``: ``examples/digital.toml``'s sampled loop on the 1-s task.

Reported per tree and configuration: trace + lower and compile time, minimum and median over the
rounds. Needs a git checkout.
"""

import argparse
import json
import os
import subprocess
import sys

import _common

WORKER = r"""
import json, os, sys, time, tomllib
from jaxuw.run import xla_setup
xla_setup.configure(2)
import jax
import numpy as np
jax.config.update("jax_enable_x64", True)
import jaxuw
from jaxuw.config import from_dict
from jaxuw.sim.rollout import rollout_metrics, rollout_trace
from jaxuw.sim.simulate import as_arrays

root = sys.argv[1]
with open(os.path.join(root, "examples", "digital.toml"), "rb") as fh:
    digital = tomllib.load(fh)
digital["task"] = {**digital.get("task", {}), "duration": 1.0, "eval_window": 0.5}
cases = {
    "canonical": {"task": {"duration": 1.0, "eval_window": 0.5}, "sim": {"dt": 5e-4, "policy": "uniform"}},
    "multirate": {"task": {"duration": 4.0, "eval_window": 1.0}},
    "digital": digital,
}
v = np.random.default_rng(0).integers(2, 512, size=(4, 7)).astype(float)
gains = jaxuw.Gains(K1=v[:, 0], K2=v[:, 1], psi=v[:, 2], gamma=v[:, 3:5] / 512, mu=v[:, 5], B=v[:, 6])
out = {"package": jaxuw.__file__}
one = jax.tree_util.tree_map(lambda a: a[0], gains)
for name, data in cases.items():
    cfg = from_dict(data)
    plant, task = as_arrays(cfg.plant, np.float64), as_arrays(cfg.task, np.float64)
    ctrl, sim = cfg.controller, cfg.sim
    metrics = jax.jit(jax.vmap(lambda g: rollout_metrics(g, plant, task, ctrl, sim)))
    trace = jax.jit(lambda g: rollout_trace(g, plant, task, ctrl, sim.program_key(trace=True))[1])
    for key, fn, g in ((name, metrics, gains), (name + " trace", trace, one)):
        if key == "canonical trace":
            continue
        g = as_arrays(g, np.float64)
        t0 = time.perf_counter()
        low = fn.trace(g).lower()
        t1 = time.perf_counter()
        program = low.compile()
        t2 = time.perf_counter()
        fit = np.asarray(program(g).fitness)
        out[key] = {"trace_lower_s": t1 - t0, "compile_s": t2 - t1, "fitness": fit.tobytes().hex()}
print(json.dumps(out))
"""


def run_tree(tree):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
    env["PYTHONPATH"] = tree
    env.pop("JAXUW_CACHE_DIR", None)
    r = subprocess.run(
        [sys.executable, "-c", WORKER, tree], cwd=tree, env=env, capture_output=True, text=True
    )
    if r.returncode != 0:
        sys.exit(f"compile_time: the worker failed in {tree}:\n{r.stderr[-2000:]}")
    row = json.loads(r.stdout.strip().splitlines()[-1])
    if not row["package"].startswith(os.path.realpath(tree)):
        sys.exit(f"compile_time: the worker imported {row['package']}, not {tree}'s package")
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default="HEAD")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args()
    import numpy as np

    with _common.baseline_tree(args.baseline, "compile_time") as (base, _):
        trees = {"this": _common.ROOT, args.baseline: base}
        rows = {name: [] for name in trees}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                rows[name].append(run_tree(tree))
        result = {}
        for case in ("canonical", "multirate", "digital", "multirate trace", "digital trace"):
            result[case] = {}
            for name in trees:
                tl = [r[case]["trace_lower_s"] for r in rows[name]]
                cs = [r[case]["compile_s"] for r in rows[name]]
                result[case][name] = {
                    "trace_lower_s_min": min(tl),
                    "trace_lower_s_median": float(np.median(tl)),
                    "compile_s_min": min(cs),
                    "compile_s_median": float(np.median(cs)),
                }
            same = rows["this"][0][case]["fitness"] == rows[args.baseline][0][case]["fitness"]
            result[case]["same_fitness_bits"] = same
            a, z = result[case]["this"], result[case][args.baseline]
            print(
                f"{case:15s} this: trace+lower {a['trace_lower_s_min']:.2f} s, compile {a['compile_s_min']:.2f} s"
                f" | {args.baseline}: trace+lower {z['trace_lower_s_min']:.2f} s, compile "
                f"{z['compile_s_min']:.2f} s (minimum of {args.rounds}) | same fitness bits: {same}",
                flush=True,
            )
        _common.write_json(
            args.json,
            {"cases": result, "baseline": args.baseline, "rounds": args.rounds},
        )


if __name__ == "__main__":
    main()
