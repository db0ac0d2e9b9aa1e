"""Step-size settings side by side: the default multirate grid against ``--set`` variants, in one process.

    python benchmarks/policy_ab.py [--variant "sim.coarse_integrator=rk4 sim.coarse_dt=5e-4"] ...
                                   [--duration 60] [--batches 4,8,16] [--repeat 3] [--devices 2] [--json FILE]

Each batch size gets a ``PopulationEvaluator`` (what ``jaxuw tune`` calls) for the default settings
and one per ``--variant`` (space-separated ``KEY=VALUE`` pairs, as ``--set`` takes them); the
evaluators are called alternately ``--repeat`` times on the same chromosomes, so the shared VM's
drift hits all alike. Reported per setting: seconds per call (one GA generation's simulations: the
minimum and the median), the steps per rollout, compile time apart, and the members re-run on the
uniform grid by the stability fallback (their time is inside the timed calls). Without ``--variant`` the
default is compared with the DP5 window step at 0.25 ms.
"""

import argparse

import _common

PREVIOUS = "sim.window_integrator=dp5 sim.window_dt=2.5e-4"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", action="append", default=[])
    _common.add_side_by_side_args(ap, repeat=3)
    args = ap.parse_args()
    _common.use_devices(args.devices)
    import numpy as np

    from jaxuw.config import ConfigError, from_dict
    from jaxuw.config_text import apply_set
    from jaxuw.opt import ga as GA
    from jaxuw.sim.evaluator import PopulationEvaluator
    from jaxuw.sim.rollout import steps_per_rollout

    settings = {"default": []}
    for v in args.variant or [PREVIOUS]:
        settings[v] = v.split()
    cfgs = {}
    for name, sets in settings.items():
        data = {
            "task": {"duration": args.duration, "eval_window": min(10.0, args.duration / 2)},
            "evaluator": {"adaptive_batch": False},
        }
        try:
            for item in sets:
                apply_set(data, item)
            cfgs[name] = from_dict(data)
        except ConfigError as exc:
            raise SystemExit(f"policy_ab: error: {exc}") from None
        print(
            f"{name}: {cfgs[name].sim.describe()}, {steps_per_rollout(cfgs[name].task, cfgs[name].sim)} steps",
            flush=True,
        )
    rows = []
    for b in (int(x) for x in args.batches.split(",")):
        evs = {name: PopulationEvaluator(cfg, b) for name, cfg in cfgs.items()}
        chrom = GA.chromosomes_to_gains(
            GA.random_valid(np.random.default_rng(0), evs["default"].batch, 9), evs["default"].cfg.ga, 2
        )
        ts = _common.alternate(evs, chrom, args.repeat)
        row = {"batch": evs["default"].batch}
        for name, ev in evs.items():
            row[name] = {
                "s_per_call_min": min(ts[name]),
                "s_per_call_median": float(np.median(ts[name])),
                "steps": steps_per_rollout(cfgs[name].task, cfgs[name].sim),
                "compile_s": ev.compile_s,
                "n_fallback": ev.n_fallback,
            }
        rows.append(row)
        base = row["default"]["s_per_call_min"]
        print(
            f"batch {row['batch']:3d}: "
            + " | ".join(
                f"{name}: {r['s_per_call_min']:.3f} s (median {r['s_per_call_median']:.3f}, compile {r['compile_s']:.1f} s, "
                f"x{r['s_per_call_min'] / base:.2f}"
                + (f", {r['n_fallback']} uniform re-runs timed in" if r["n_fallback"] else "")
                + ")"
                for name, r in row.items()
                if name != "batch"
            ),
            flush=True,
        )
    _common.write_json(
        args.json, {"rows": rows, "settings": settings, "duration": args.duration, "devices": args.devices}
    )


if __name__ == "__main__":
    main()
