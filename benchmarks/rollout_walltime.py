"""Wall time of one 60-s rollout and of a batch of 16, compile and run apart.

    python benchmarks/rollout_walltime.py [--duration 60] [--devices 2] [--json FILE]
    python benchmarks/rollout_walltime.py --json benchmarks/rollout_walltime.json   # the committed results

Single rollout: ``jaxuw.sim.rollout.rollout_metrics_jit`` on the paper's GA gains. Batch of 16: the GA's
``PopulationEvaluator`` (one jit(vmap) call, population sharded over 1 and over ``--devices`` devices).
"""

import argparse
import time

import _common  # noqa: F401
import jax
import numpy as np

import jaxuw
from jaxuw.config import from_dict
from jaxuw.config.settings import GASettings
from jaxuw.opt import ga as GA
from jaxuw.sim.evaluator import PopulationEvaluator
from jaxuw.sim.rollout import rollout_metrics_jit, steps_per_rollout
from jaxuw.sim.simulate import as_arrays


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--devices", type=int, default=2)
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(args.devices)
    cfg = from_dict({"task": {"duration": args.duration}})
    out = {
        "duration_s": args.duration,
        "dt_s": cfg.sim.dt,
        "grid": cfg.sim.describe(),
        "policy": cfg.sim.policy,
        "steps": steps_per_rollout(cfg.task, cfg.sim),
    }
    with jax.enable_x64(True):
        args64 = (
            as_arrays(jaxuw.PAPER_GA, np.float64),
            as_arrays(cfg.plant, np.float64),
            as_arrays(cfg.task, np.float64),
        )
        t0 = time.perf_counter()
        lowered = rollout_metrics_jit.lower(*args64, ctrl=cfg.controller, sim=cfg.sim).compile()
        out["single_compile_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        jax.block_until_ready(lowered(*args64, ctrl=cfg.controller, sim=cfg.sim))
        out["single_run_s"] = time.perf_counter() - t0
    print(
        f"one {args.duration:g}-s rollout: compile {out['single_compile_s']:.2f} s, run {out['single_run_s']:.2f} s"
    )
    chrom = GA.random_valid(np.random.default_rng(0), 16, 9)
    chrom[0] = GA.encode(np.array([1, 19, 470, 288, 29, 47, 27]), 9)
    chrom = GA.chromosomes_to_gains(chrom, GASettings(), 2)
    for nd in sorted({1, args.devices}):
        ev = PopulationEvaluator(
            from_dict({"task": {"duration": args.duration}, "evaluator": {"devices": nd}}), 16
        )
        t0 = time.perf_counter()
        ev(chrom)
        run = time.perf_counter() - t0
        out[f"batch16_{nd}dev_compile_s"], out[f"batch16_{nd}dev_run_s"] = ev.compile_s, run
        print(
            f"batch of 16 on {nd} device(s): compile {ev.compile_s:.2f} s, run {run:.2f} s "
            f"({1e6 * run / (16 * out['steps']):.2f} us per chromosome-step)",
            flush=True,
        )
    _common.write_json(args.json, out)


if __name__ == "__main__":
    main()
