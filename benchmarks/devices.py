"""One host device vs two: the paper GA and one evaluation of a population of 1024, in one process.

    python benchmarks/devices.py                   # paper GA (16 × 50, 60 s) and P = 1024 (10-s simulations)
    python benchmarks/devices.py --quick           # 16 × 3 generations of 2-s simulations, P = 64 of 1 s
    python benchmarks/devices.py --json benchmarks/devices.json   # the committed results

The process exposes two host devices (CPU cores); each case runs with ``evaluator.devices = 1`` and then
``evaluator.devices = 2`` (the population axis sharded over both), through the same code as ``jaxuw tune``
(``jaxuw.tune``) and its evaluator (``PopulationEvaluator``). Compile and run time are reported apart.
"""

import argparse
import time

import _common
import numpy as np

import jaxuw
from jaxuw.config import from_dict
from jaxuw.opt import ga as GA
from jaxuw.sim.evaluator import PopulationEvaluator
from jaxuw.sim.rollout import steps_per_rollout


def ga_case(devices, quick):
    data = {"evaluator": {"devices": devices}}
    if quick:
        data.update(task={"duration": 2.0, "eval_window": 1.0}, ga={"generations": 3})
    cfg = from_dict(data)
    res = jaxuw.tune(cfg)
    return {
        "case": "paper GA",
        "devices": devices,
        "compile_s": res.compile_s,
        "run_s": res.run_s,
        "simulations": res.n_evaluations,
        "best_fitness": res.best_fitness,
        "best_chromosome": res.best_chromosome,
    }


def population_case(devices, quick, population):
    duration = 1.0 if quick else 10.0
    cfg = from_dict(
        {"task": {"duration": duration, "eval_window": duration / 2}, "evaluator": {"devices": devices}}
    )
    chroms = GA.chromosomes_to_gains(
        GA.random_valid(np.random.default_rng(0), population, cfg.ga.bits), cfg.ga, 2
    )
    ev = PopulationEvaluator(cfg, population)
    t0 = time.perf_counter()
    out = ev(chroms)
    run = time.perf_counter() - t0
    steps = steps_per_rollout(cfg.task, cfg.sim)  # integrator steps under sim.policy
    return {
        "case": f"P = {population}, {duration:g}-s simulations",
        "devices": devices,
        "compile_s": ev.compile_s,
        "run_s": run,
        "simulations": population,
        "us_per_chromosome_step": 1e6 * run / (population * steps),
        "n_diverged": int(out["diverged"].sum()),
        "fitness_sum": float(np.sum(out["fitness"][~out["diverged"]])),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--population", type=int, help="population of the second case (default 1024; --quick 64)")
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(2)
    pop = args.population or (64 if args.quick else 1024)
    rows = []
    for case in (lambda d: ga_case(d, args.quick), lambda d: population_case(d, args.quick, pop)):
        for d in (1, 2):
            rows.append(case(d))
            r = rows[-1]
            print(
                f"{r['case']:34s} {d} device(s): compile {r['compile_s']:6.2f} s  run {r['run_s']:8.1f} s  "
                f"({r['simulations']} simulations)",
                flush=True,
            )
    for a, b in zip(rows[::2], rows[1::2]):
        print(f"{a['case']}: 2 devices {a['run_s'] / b['run_s']:.2f}x faster than 1")
    ga1, ga2 = rows[0], rows[1]
    print(
        "same best chromosome on 1 and 2 devices:",
        ga1["best_chromosome"] == ga2["best_chromosome"],
        f"(fitness {ga1['best_fitness']:.9g} vs {ga2['best_fitness']:.9g})",
    )
    _common.write_json(args.json, {"rows": rows})


if __name__ == "__main__":
    main()
