"""Wall time of the paper's GA through ``jaxuw.tune`` (the code path of ``jaxuw tune``).

    python benchmarks/ga_walltime.py                  # 16 × 50 generations, 60-s simulations, default dt
    python benchmarks/ga_walltime.py --quick          # 16 × 3 generations, 10-s simulations
    python benchmarks/ga_walltime.py --json out.json  # also write the figures as JSON

Reports compile time and run time separately, simulations per second, chromosome-steps per second
and simulated seconds per wall second.
"""

import argparse
import tempfile
import time

import _common  # noqa: F401

import jaxuw
from jaxuw.sim.rollout import steps_per_rollout
from jaxuw.config import from_dict


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--dt", type=float, help="sim.dt, the reference (uniform-policy) step (default: jaxuw's)")
    ap.add_argument("--devices", type=int, default=2, help="host devices (CPU cores) to shard over; default 2")
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(args.devices)
    data = {"task": {"duration": 10.0}, "ga": {"generations": 3}} if args.quick else {}
    if args.dt:
        data.setdefault("sim", {})["dt"] = args.dt
    cfg = from_dict(data)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        res = jaxuw.tune(cfg, out=out + "/run")
        total = time.perf_counter() - t0
    steps = steps_per_rollout(cfg.task, cfg.sim)  # integrator steps under sim.policy
    fig = {
        "population": cfg.ga.population, "generations": cfg.ga.generations, "duration_s": cfg.task.duration,
        "dt_s": cfg.sim.dt, "grid": cfg.sim.describe(), "dtype": cfg.sim.precision, "compile_s": res.compile_s, "run_s": res.run_s,
        "total_s": total, "simulations": res.n_evaluations, "simulations_per_s": res.n_evaluations / res.run_s,
        "chromosome_steps_per_s": res.n_evaluations * steps / res.run_s,
        "us_per_chromosome_step": 1e6 * res.run_s / (res.n_evaluations * steps),
        "simulated_s_per_wall_s": res.n_evaluations * cfg.task.duration / res.run_s,
        "best_fitness": res.best_fitness, "best_gains": jaxuw.Gains.as_dict(res.best_gains),
    }
    for k, v in fig.items():
        print(f"{k:26s} {v}")
    _common.write_json(args.json, fig)


if __name__ == "__main__":
    main()
