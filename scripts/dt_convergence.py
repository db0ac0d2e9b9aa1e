"""Step-size evidence for the default dt (docs/MODEL.md §4): fitness at dt, dt/2, dt/4 (and 2·dt).

Evaluates the paper's gain sets, the PD baseline and high-gain corners of the GA box over the full
60-s scenario and prints, per gain set, the fitness at each step and its relative change from the
finest step. Usage::

    python scripts/dt_convergence.py [--duration 60] [--dt 0.0005] [--json FILE]
"""

import argparse
import json
import time

import numpy as np

import jaxuw
from jaxuw.config import from_dict
from jaxuw.config.params import Gains
from jaxuw.opt import ga as GA

CORNERS = {
    "all genes 511": [511, 511, 511, 511, 511, 511, 511],
    "K1=511,K2=511 rest paper": [511, 511, 470, 288, 29, 47, 27],
    "psi=511,B=511 rest paper": [1, 19, 511, 288, 29, 47, 511],
    "K2=511,psi=511,mu=1": [1, 511, 511, 288, 29, 1, 27],
    "mu=1,B=511": [1, 19, 470, 288, 29, 1, 511],
}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--dt", type=float, default=5e-4)
    ap.add_argument("--random", type=int, default=3, help="also this many random chromosomes (seed 0)")
    ap.add_argument("--json")
    args = ap.parse_args()
    ga = jaxuw.GASettings()
    sets = {"paper-ga": jaxuw.PAPER_GA, "paper-manual": jaxuw.PAPER_MANUAL}
    for name, genes in CORNERS.items():
        sets[name] = Gains(*(np.asarray(x) for x in GA.genes_to_gains(np.array(genes), ga)))
    for i, genes in enumerate(GA.decode(GA.random_valid(np.random.default_rng(0), args.random, 9), 9)):
        sets[f"random {i}: {list(genes)}"] = GA.genes_to_gains(genes, ga)
    names = list(sets)
    batch = jaxuw.stack_gains([sets[n] for n in names])
    steps = [2 * args.dt, args.dt, args.dt / 2, args.dt / 4]
    table = {n: {} for n in names + ["pd"]}
    for dt in steps:
        cfg = from_dict({"task": {"duration": args.duration}, "sim": {"dt": dt, "policy": "uniform"}})
        t0 = time.perf_counter()
        out = jaxuw.evaluate(batch, cfg)
        pd = jaxuw.simulate(jaxuw.PAPER_PD, config=cfg)
        print(f"dt = {dt:g} s: {time.perf_counter() - t0:.1f} s wall", flush=True)
        for i, n in enumerate(names):
            table[n][dt] = float(out["fitness"][i])
        table["pd"][dt] = pd.fitness
    ref = steps[-1]
    print(
        f"\n{'gain set':44s}"
        + "".join(f"{f'dt={dt:g}':>14s}" for dt in steps)
        + f"{'rel@dt':>10s}{'rel@dt/2':>10s}"
    )
    for n, row in table.items():
        rel = [
            abs(row[dt] - row[ref]) / abs(row[ref]) if np.isfinite(row[dt]) else np.inf for dt in steps[1:3]
        ]
        print(
            f"{n[:44]:44s}" + "".join(f"{row[dt]:14.6g}" for dt in steps) + "".join(f"{r:10.1e}" for r in rel)
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({n: {str(k): v for k, v in row.items()} for n, row in table.items()}, fh, indent=2)


if __name__ == "__main__":
    main()
