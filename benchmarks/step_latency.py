"""Latency of one integrator step of a small batch: what a late GA generation pays per step.

    python benchmarks/step_latency.py [--batches 2,4,8,16] [--devices 2] [--horizon 2] [--repeat 10] [--kernel auto]

Each batch size gets its own ``PopulationEvaluator`` (compiled once, compile time reported apart)
and is timed ``--repeat`` times on the uniform grid; the minimum is reported (the machine is a
shared VM whose timings scatter by ±20 %), with the maximum beside it. These are RK4 steps; the default
GA run's wall time is ≈ Σ_calls (19 200 SRK4 steps, each ≈ 2.4 RK4 steps, + 24 000 QSRK5 steps, each
about an SRK4 step, at a batch of 2–4 per device) × (this latency at that generation's batch size).
"""

import argparse
import time

import _common


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", default="2,4,8,16")
    ap.add_argument("--devices", type=int, default=2)
    ap.add_argument(
        "--horizon", type=float, default=2.0, help="simulated seconds per call (uniform 0.1-ms grid)"
    )
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--kernel", default="auto", choices=("auto", "generic"))
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(args.devices)
    import numpy as np

    from jaxuw.config import from_dict
    from jaxuw.opt import ga as GA
    from jaxuw.sim.evaluator import PopulationEvaluator
    from jaxuw.sim.rollout import steps_per_rollout

    cfg = from_dict(
        {
            "task": {"duration": args.horizon, "eval_window": args.horizon / 2},
            "sim": {"policy": "uniform", "kernel": args.kernel},
            "evaluator": {"adaptive_batch": False},
        }
    )
    n = steps_per_rollout(cfg.task, cfg.sim)
    rows = []
    for b in (int(x) for x in args.batches.split(",")):
        ev = PopulationEvaluator(cfg, b)
        chrom = GA.chromosomes_to_gains(GA.random_valid(np.random.default_rng(0), ev.batch, 9), cfg.ga, 2)
        ev(chrom)
        ts = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            ev(chrom)
            ts.append(time.perf_counter() - t0)
        rows.append(
            {
                "batch": ev.batch,
                "steps": n,
                "compile_s": ev.compile_s,
                "us_per_step_min": 1e6 * min(ts) / n,
                "us_per_step_max": 1e6 * max(ts) / n,
            }
        )
        print(
            f"batch {ev.batch:4d} ({ev.batch // len(ev.devices)} per device): {rows[-1]['us_per_step_min']:7.2f} µs/step "
            f"(max {rows[-1]['us_per_step_max']:.2f}), compile {ev.compile_s:.1f} s",
            flush=True,
        )
    _common.write_json(args.json, {"rows": rows, "kernel": args.kernel, "devices": args.devices})


if __name__ == "__main__":
    main()
