"""A higher-order step inside the evaluation window: accuracy against the quarter-step reference, and cost.

    python benchmarks/window_methods.py [--scenario 20|60] [--batches 1,2,4,8] [--json FILE]

Until issue 12's fourth session the multirate policy integrated the evaluation window (and the 2-s
margin before it) with RK4 at 0.1 ms, because f̃_T needs a fine step (docs/MODEL.md §4.2). This script
asks whether a 5th-order step at a larger step does the same work for less: RK4 at 0.5 ms up to the
margin, then the window method. Its answer (DP5 at 0.25 ms) was the default from the fourth to the seventh session (QSRK5 at 0.5 ms since,
docs/MODEL.md §4.2); the JSON files made before that label RK4 0.1 ms as the default.

1. Accuracy: |F / F_ref − 1| for the accuracy guard's sample (``guard_sample``), F_ref = uniform RK4
   at 25 µs; scenario ``20`` is the guard's (20 s, current step at 12 s), ``60`` the paper's.
2. Cost: µs per step of a batch of P on one device for the fused RK4 and DP5 kernels (minimum of 7
   calls of 4 000 steps, compile excluded) and the fusions in the compiled loop's body.

The window segments are built from the rollout's own pieces (``kernel.make_step`` with the method,
``rollout.make_body``, ``finish_metrics``), so the comparison differs only in the window's integrator.
"""

import argparse
import math
import re
import time

import _common
import jax
import jax.numpy as jnp
import numpy as np

import jaxuw
from jaxuw.config import Config, from_dict
from jaxuw.control.controller import rbf_centres
from jaxuw.model.task import prepare
from jaxuw.opt import ga as GA
from jaxuw.sim import kernel
from jaxuw.sim import rollout as R
from jaxuw.sim.closed_loop import initial_state
from jaxuw.sim.conditioning import guard_sample

#: (label, window integrator, window step): the previous default first
WINDOWS = [("rk4 0.1 ms (previous default)", "rk4", 1e-4), ("rk4 0.2 ms", "rk4", 2e-4), ("dp5 0.2 ms", "dp5", 2e-4),
           ("dp5 0.25 ms (previous default)", "dp5", 2.5e-4), ("dp5 0.4 ms", "dp5", 4e-4)]


def plan(task, coarse, margin, h):
    """[(integrator, step, n steps, first in-window step)]: RK4 at ``coarse`` (0 → t_w − margin), then ``h``."""
    tw = task.duration - task.eval_window
    segs, ts = [], 0.0
    if coarse:
        nc = int(math.floor((tw - margin) / coarse + 1e-9))
        segs.append(("rk4", coarse, nc, nc))
        ts = nc * coarse
    return segs, ts, int(round((task.duration - ts) / h)), int(math.ceil((tw - ts) / h - 1e-9))


def segments_rollout(cfg, segs):
    """jit(vmap(gains -> (fitness, max|f̃_T|))) over ``segs`` = [(integrator, step, n, first in-window step)],
    run one after the other from t = 0 with the rollout's own scan body."""
    plant, ctrl, sim = cfg.plant, cfg.controller, cfg.sim

    def one(g):
        task = prepare(cfg.task)
        x0 = initial_state(g, plant, task, ctrl)
        centres = jnp.asarray(rbf_centres(ctrl, 2), x0.phi.dtype)
        zeros = jnp.zeros_like(x0.phi)
        carry, t0 = (x0, R.is_bad(x0, sim.max_speed), zeros, zeros, ()), 0.0
        for name, hs, n, kwin in segs:
            step = kernel.make_step(g, plant, task, ctrl, centres, name)
            body = R.make_body(step, R.Segment(int(round(t0 / hs)), hs, n, kwin, 1), sim, x0.phi.dtype, record=False)
            carry, _ = R.scan_segment(body, carry, jnp.arange(n, dtype=jnp.int32))  # adds the carried time table
            t0 += n * hs
        metrics = R.finish_metrics(step, carry, jnp.asarray(t0), hs)[0]
        return metrics.fitness, metrics.max_abs_ftilde

    return jax.jit(jax.vmap(one))


def fitness(gains, cfg, integrator, h, coarse=5e-4, margin=2.0):
    segs, ts, nw, kw = plan(cfg.task, coarse, margin, h)
    if abs(ts / h - round(ts / h)) > 1e-9:
        raise SystemExit(f"switch time {ts} s is not on the {h}-s grid")
    segs.append((integrator, h, nw, kw))
    return np.asarray(segments_rollout(cfg, segs)(gains)[0]), sum(s[2] for s in segs)


def latency(integrator, P, n=4000, repeats=7):
    """µs per step of a batch of P random valid chromosomes, one segment of n steps at 0.1 ms."""
    genes = GA.decode(GA.random_valid(np.random.default_rng(0), P, 9), 9)
    gains = GA.genes_to_gains(genes, jaxuw.GASettings())
    t = time.perf_counter()
    compiled = segments_rollout(Config(), [(integrator, 1e-4, n, n // 2)]).lower(gains).compile()
    compile_s = time.perf_counter() - t
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(gains))
        best = min(best, time.perf_counter() - t)
    return {"compile_s": compile_s, "us_per_step": best / n * 1e6, "fusions": loop_fusions(compiled.as_text())}


def loop_fusions(hlo: str) -> int:
    """Fusions in the body of the compiled program's (one) while loop: the kernels launched per step."""
    name = re.search(r"body=%([\w.\-]+)", hlo).group(1)
    start = hlo.index(f"%{name} (")
    return hlo[start:hlo.index("\n}\n", start)].count(" fusion(")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", choices=["20", "60"], default="20")
    ap.add_argument("--batches", default="1,2,4,8")
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(1)
    jax.config.update("jax_enable_x64", True)  # float64, as the default sim.precision
    cfg = (from_dict({"task": {"duration": 20.0, "eval_window": 10.0}, "plant": {"current": {"step_time": 12.0}}})
           if args.scenario == "20" else Config())
    names, genes = guard_sample()
    gains = GA.genes_to_gains(genes, jaxuw.GASettings())
    ref, _ = fitness(gains, cfg, "rk4", 2.5e-5, coarse=0.0)
    rows = {}
    print(f"{args.scenario}-s scenario; |F/F_ref - 1|, F_ref = uniform RK4 at 25 us\n")
    print("| window method | steps | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(names))
    for label, integrator, h in WINDOWS:
        f, steps = fitness(gains, cfg, integrator, h)
        err = np.abs(f / ref - 1)
        rows[label] = {"steps": steps, "rel_diff": dict(zip(names, err.tolist()))}
        print(f"| {label} | {steps} | " + " | ".join(f"{e:.1e}" for e in err) + " |", flush=True)
    cost = {}
    print("\n| P | " + " | ".join(f"{m} µs/step (fusions)" for m in ("rk4", "dp5")) + " |\n|---|---|---|")
    for P in [int(b) for b in args.batches.split(",")]:
        cost[P] = {m: latency(m, P) for m in ("rk4", "dp5")}
        print(f"| {P} | " + " | ".join(f"{cost[P][m]['us_per_step']:.2f} ({cost[P][m]['fusions']})" for m in ("rk4", "dp5"))
              + " |", flush=True)
    _common.write_json(args.json, {"scenario": args.scenario, "names": names, "accuracy": rows, "cost": cost})


if __name__ == "__main__":
    main()
