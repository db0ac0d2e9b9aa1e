"""The fused kernel of this checkout against the one of another git revision, side by side in one process.

    python benchmarks/kernel_ab.py [--baseline REV] [--policy default|rk4|dp5] [--duration 60]
                                   [--batches 4,8,16] [--repeat 4] [--devices 2] [--json FILE]

``jaxuw/sim/kernel.py`` of ``--baseline`` (default ``HEAD``) is loaded from git as a second module;
each batch size gets a ``PopulationEvaluator`` with this checkout's kernel and one with the
baseline's (everything else is this checkout's code), and the two are called alternately
``--repeat`` times, so that the shared VM's drift (±20 % and more over minutes) hits both alike.
Reported: µs per step of the batch (minimum and median), compile time apart. ``--policy default``
is the default multirate grid (what ``jaxuw tune`` runs); ``rk4`` / ``dp5`` a uniform grid of that
method (0.5 ms / 0.25 ms). The baseline kernel must keep ``make_step``'s signature; one without a
``time_table`` runs with its time functions inside the step (``jaxuw.sim.rollout.make_body``).
Needs a git checkout.
"""

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile

import _common

SIMS = {"default": {}, "rk4": {"policy": "uniform", "dt": 5e-4}, "dp5": {"policy": "uniform", "integrator": "dp5", "dt": 2.5e-4}}


def load_kernel(rev):
    try:
        src = subprocess.run(["git", "show", f"{rev}:jaxuw/sim/kernel.py"], cwd=_common.ROOT, check=True,
                             capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        sys.exit(f"kernel_ab: error: cannot read jaxuw/sim/kernel.py at {rev!r} from git ({exc})")
    path = os.path.join(tempfile.mkdtemp(), "kernel_baseline.py")
    with open(path, "w") as fh:
        fh.write(src)
    spec = importlib.util.spec_from_file_location("kernel_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default="HEAD")
    ap.add_argument("--policy", default="default", choices=tuple(SIMS))
    _common.add_side_by_side_args(ap, repeat=4)
    args = ap.parse_args()
    _common.use_devices(args.devices)
    import numpy as np

    from jaxuw.config import from_dict
    from jaxuw.opt import ga as GA
    from jaxuw.opt.evaluator import PopulationEvaluator
    from jaxuw.sim import kernel
    from jaxuw.sim.rollout import steps_per_rollout

    baseline = load_kernel(args.baseline)
    task = {"duration": args.duration, "eval_window": min(10.0, args.duration / 2)}  # the paper window, or half
    cfg = from_dict({"task": task, "sim": {**SIMS[args.policy], "adaptive_batch": False}})
    n = steps_per_rollout(cfg.task, cfg.sim)
    print(f"{cfg.sim.describe()}; {args.duration:g} s, {n} steps; this checkout vs {args.baseline}", flush=True)
    current, rows = kernel.make_step, []
    for b in (int(x) for x in args.batches.split(",")):
        evs = {}
        try:
            for name, make in (("this", current), ("baseline", baseline.make_step)):
                kernel.make_step = make
                evs[name] = PopulationEvaluator(cfg, b)
        finally:
            kernel.make_step = current
        chrom = GA.random_valid(np.random.default_rng(0), evs["this"].batch, 9)
        ts = _common.alternate(evs, chrom, args.repeat)
        row = {"batch": evs["this"].batch, "steps": n}
        for name, ev in evs.items():
            row[name] = {"us_per_step_min": 1e6 * min(ts[name]) / n, "us_per_step_median": 1e6 * float(np.median(ts[name])) / n,
                         "compile_s": ev.compile_s}
        rows.append(row)
        a, z = row["this"], row["baseline"]
        print(f"batch {row['batch']:3d}: this {a['us_per_step_min']:6.2f} µs/step (median {a['us_per_step_median']:.2f}, "
              f"compile {a['compile_s']:.1f} s) | {args.baseline} {z['us_per_step_min']:6.2f} (median "
              f"{z['us_per_step_median']:.2f}, compile {z['compile_s']:.1f} s) | ratio "
              f"{a['us_per_step_min'] / z['us_per_step_min']:.2f}", flush=True)
    _common.write_json(args.json, {"rows": rows, "baseline": args.baseline, "policy": args.policy,
                                   "duration": args.duration, "devices": args.devices})


if __name__ == "__main__":
    main()
