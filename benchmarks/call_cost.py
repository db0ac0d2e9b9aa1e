"""Seconds per compiled GA call against its batch size, and one loop against one loop per segment.

    python benchmarks/call_cost.py [--sizes 4,6,8,12,16,32] [--duration 60] [--repeat 3] [--one-loop-ab] [--json FILE]

Each size is one program of the default multirate grid (``evaluator.adaptive_batch = false`` with the
evaluator's batch set to the size, so 3 and 6 per device are measured too), compiled first (reported
apart) and then called ``--repeat`` times in turn with the others on random valid chromosomes (seed 0):
the minimum per call and per chromosome. On a CPU with one kernel per loop the cost per chromosome is
flat, which is why ``evaluator.call_sizes = "split"`` runs a large
generation as several calls of 2–4 chromosomes per device. ``--one-loop-ab``: for each size also an
evaluator with ``sim.one_loop = false`` in the same process, called alternately (compile and call times).
"""

import argparse
import time

import _common


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="4,6,8,12,16,32")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--devices", type=int, default=2)
    ap.add_argument("--one-loop-ab", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(args.devices)
    import numpy as np

    from jaxuw.config import from_dict
    from jaxuw.opt import ga as GA
    from jaxuw.settings import GASettings

    modes = {"one_loop": True, "per_segment": False} if args.one_loop_ab else {"one_loop": True}
    evs, chroms = {}, {}
    for size in (int(s) for s in args.sizes.split(",")):
        chroms[size] = GA.chromosomes_to_gains(
            GA.random_valid(np.random.default_rng(0), size, 9), GASettings(), 2
        )
        for name, one in modes.items():
            cfg = from_dict(
                {
                    "task": {"duration": args.duration, "eval_window": min(10.0, args.duration / 2)},
                    "sim": {"one_loop": one},
                    "evaluator": {"adaptive_batch": False},
                }
            )
            ev, _ = _common.evaluator_of_size(cfg, size, chroms[size])
            evs[(size, name)] = ev
            print(f"size {size:3d} {name}: compiled in {ev.compile_s:.1f} s", flush=True)
    times = {k: [] for k in evs}
    for _ in range(args.repeat):
        for (size, name), ev in evs.items():
            t0 = time.perf_counter()
            ev(chroms[size])
            times[(size, name)].append(time.perf_counter() - t0)
    rows = []
    for (size, name), ts in times.items():
        rows.append(
            {
                "size": size,
                "mode": name,
                "s_per_call_min": min(ts),
                "s_per_call_median": float(np.median(ts)),
                "s_per_chromosome": min(ts) / size,
                "compile_s": evs[(size, name)].compile_s,
            }
        )
        print(
            f"size {size:3d} {name:11s}: {min(ts):.3f} s per call (median {np.median(ts):.3f}), "
            f"{min(ts) / size:.4f} s per chromosome",
            flush=True,
        )
    _common.write_json(
        args.json, {"rows": rows, "duration": args.duration, "devices": args.devices, "repeat": args.repeat}
    )


if __name__ == "__main__":
    main()
