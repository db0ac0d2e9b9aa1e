"""Two of the CLI's XLA options against their absence, side by side: one kernel per loop (against
XLA's per-fusion dispatch) or 512-bit vectors (against XLA's default 256).

    python benchmarks/loop_kernel_ab.py [--compare loop-kernel|vector-width|library] [--duration 60] [--batches 4,8,16]
                                        [--repeat 4] [--devices 2] [--json FILE]

XLA reads ``XLA_FLAGS`` once per process, so the two settings cannot share one: this script starts
two worker processes and calls them in turn. ``--compare loop-kernel``: the CLI's options
(:mod:`jaxuw.run.xla_setup`: one kernel per loop) against ``JAXUW_LOOP_KERNEL=0`` (XLA's per-fusion
dispatch); ``vector-width``: the CLI's options against ``XLA_FLAGS=--xla_cpu_prefer_vector_width=256``
(on a CPU without AVX-512 the two are the same program); ``library``: both without the one-kernel
loops (a library process that does not call :func:`jaxuw.run.xla_setup.configure`), with
``sim.stage_values`` ``"stored"`` (the default) and ``"recomputed"``. Each worker holds a compiled
``PopulationEvaluator`` per batch size on the default multirate grid, and calls them alternately on
the same chromosomes, so that the machine's drift hits both alike. Reported per batch: seconds per
call (minimum and median), compile time apart, and the largest relative fitness difference between
the two.
"""

import argparse
import json
import os
import subprocess
import sys

import _common

STAGE_VALUES_ENV = "JAXUW_AB_STAGE_VALUES"  # the worker's sim.stage_values (default: the default)
COMPARISONS = {
    "loop-kernel": {"one-kernel": {}, "per-fusion": {"JAXUW_LOOP_KERNEL": "0"}},
    "library": {
        "per-fusion-stored": {"JAXUW_LOOP_KERNEL": "0"},
        "per-fusion-recomputed": {"JAXUW_LOOP_KERNEL": "0", STAGE_VALUES_ENV: "recomputed"},
    },
    "vector-width": {"cli": {}, "width-256": {"XLA_FLAGS": "--xla_cpu_prefer_vector_width=256"}},
}


def worker(args):
    _common.use_devices(args.devices)
    import time

    import jax
    import numpy as np

    from jaxuw.config import from_dict
    from jaxuw.opt import ga as GA
    from jaxuw.run.xla_setup import loops_are_one_kernel

    cfg = from_dict(
        {
            "task": {"duration": args.duration, "eval_window": min(10.0, args.duration / 2)},
            "sim": {"stage_values": os.environ.get(STAGE_VALUES_ENV, "stored")},
            "evaluator": {"adaptive_batch": False},
        }
    )
    evs, chroms = {}, {}
    nd = args.devices or len(jax.devices())
    for b in (int(x) for x in args.batches.split(",")):
        if b % nd or b // nd < 2:  # the evaluator's sizes: a multiple of the devices, ≥ 2 per device
            raise SystemExit(f"--batches: {b} is not a multiple of {nd} devices with at least 2 per device")
        chroms[b] = GA.chromosomes_to_gains(GA.random_valid(np.random.default_rng(0), b, 9), cfg.ga, 2)
        evs[b], fit = _common.evaluator_of_size(cfg, b, chroms[b])
        print(
            json.dumps(
                {
                    "batch": b,
                    "compile_s": evs[b].compile_s,
                    "fitness": np.asarray(fit).tolist(),
                    "one_kernel": loops_are_one_kernel(),
                    "xla_flags": os.environ.get("XLA_FLAGS", ""),
                }
            ),
            flush=True,
        )
    for line in sys.stdin:
        b = int(line)
        t0 = time.perf_counter()
        evs[b](chroms[b])
        print(time.perf_counter() - t0, flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common.add_side_by_side_args(ap, repeat=4)
    ap.add_argument("--compare", choices=tuple(COMPARISONS), default="loop-kernel")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    import numpy as np

    MODES = COMPARISONS[args.compare]
    batches = [int(x) for x in args.batches.split(",")]
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--worker",
        "--duration",
        str(args.duration),
        "--batches",
        args.batches,
        "--devices",
        str(args.devices),
    ]
    procs, info = {}, {}
    for name, extra in MODES.items():  # one after the other: compilation is timed without the other running
        env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
        env.update(extra)
        procs[name] = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        info[name] = {}
        for _ in batches:
            row = json.loads(procs[name].stdout.readline())
            info[name][row["batch"]] = row
            print(
                f"{name}: batch {row['batch']} compiled in {row['compile_s']:.1f} s "
                f"(XLA_FLAGS {row['xla_flags']!r})",
                flush=True,
            )
    times = _common.alternate_workers(procs, batches, args.repeat)
    rows = []
    for b in batches:
        fa, fb = (np.asarray(info[n][b]["fitness"]) for n in MODES)
        row = {"batch": b, "max_rel_fitness_diff": float(np.max(np.abs(fa - fb) / np.abs(fb)))}
        for name in MODES:
            row[name] = {
                "s_per_call_min": min(times[name][b]),
                "s_per_call_median": float(np.median(times[name][b])),
                "compile_s": info[name][b]["compile_s"],
            }
        rows.append(row)
        (na, a), (no, o) = ((n, row[n]) for n in MODES)
        print(
            f"batch {b:3d}: {na} {a['s_per_call_min']:.3f} s (median {a['s_per_call_median']:.3f}) | "
            f"{no} {o['s_per_call_min']:.3f} s (median {o['s_per_call_median']:.3f}) | "
            f"x{a['s_per_call_min'] / o['s_per_call_min']:.2f} | fitness max rel. diff "
            f"{row['max_rel_fitness_diff']:.1e}",
            flush=True,
        )
    _common.write_json(
        args.json,
        {
            "rows": rows,
            "compare": args.compare,
            "duration": args.duration,
            "devices": args.devices,
            "repeat": args.repeat,
        },
    )


if __name__ == "__main__":
    main()
