"""Fitness error of the multirate policy against the uniform 0.1-ms grid, per switch margin.

    python benchmarks/multirate_margin.py [--margins 0.1,0.2,0.5,1,2,4] [--json FILE]

Gains: the default GA run's best (seed 0), the all-511 corner and a random high-gain chromosome;
scenarios: the paper's 60 s, and 20 s with the current step at 12, 8 or 4 s (the accuracy guard's
20-s scenario is the first). Prints |F_multirate / F_uniform − 1| per margin.
"""

import argparse

import _common
import numpy as np

import jaxuw
from jaxuw.config import from_dict
from jaxuw.opt import ga as GA

# rk4-window-GA-best: the GA's best with the RK4 0.1-ms window step (a sample member)
GENES = {
    "rk4-window-GA-best": [293, 230, 508, 178, 478, 378, 463],
    "all-511": [511] * 7,
    "random-7": [315, 391, 196, 235, 510, 412, 502],
}
SCENARIOS = {"60 s": {}}
SCENARIOS.update(
    {
        f"20 s, step at {st:g} s": {
            "task": {"duration": 20.0, "eval_window": 10.0},
            "plant": {"current": {"step_time": st}},
        }
        for st in (12.0, 8.0, 4.0)
    }
)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--margins", default="0.1,0.2,0.5,1,2,4")
    ap.add_argument("--json")
    args = ap.parse_args()
    margins = [float(m) for m in args.margins.split(",")]
    gains = GA.genes_to_gains(np.array(list(GENES.values())), jaxuw.GASettings())
    rows = []
    print("| scenario | gains | " + " | ".join(f"margin {m:g} s" for m in margins) + " |")
    print("|---|---|" + "---|" * len(margins))
    for label, base in SCENARIOS.items():
        ref = jaxuw.evaluate(gains, from_dict({**base, "sim": {"policy": "uniform"}}))["fitness"]
        errs = np.array(
            [
                np.abs(
                    jaxuw.evaluate(gains, from_dict({**base, "sim": {"switch_margin": m}}))["fitness"] / ref
                    - 1
                )
                for m in margins
            ]
        ).T
        for name, e, r in zip(GENES, errs, ref):
            print(f"| {label} | {name} | " + " | ".join(f"{v:.1e}" for v in e) + " |", flush=True)
            rows.append(
                {
                    "scenario": label,
                    "gains": name,
                    "uniform_fitness": float(r),
                    "rel_err": dict(zip(map(str, margins), map(float, e))),
                }
            )
    _common.write_json(args.json, {"rows": rows})


if __name__ == "__main__":
    main()
