"""Cost per chromosome-step of jaxuw's compiled population evaluator against the population size.

    python benchmarks/scaling.py [--populations 1,4,16,64,256,1024,4096] [--kernel generic] [--plot PNG] [--json FILE]
    python benchmarks/scaling.py --plot benchmarks/scaling.png --json benchmarks/scaling.json   # the committed results

On the uniform RK4 grid of sim.dt (the reference). Each size runs a fixed budget of about --budget
chromosome-steps (at least 200 steps), after its compilation (reported apart).
"""

import argparse

import _common

from jaxuw.config import from_dict


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--populations", default="1,4,16,64,256,1024,4096")
    ap.add_argument("--budget", type=float, default=4e6, help="chromosome-steps per measurement")
    ap.add_argument("--plot")
    ap.add_argument(
        "--devices", type=int, default=2, help="host devices (CPU cores) to shard over; default 2"
    )
    ap.add_argument(
        "--kernel",
        default="auto",
        choices=("auto", "generic"),
        help="sim.kernel: the fused 2-link kernel (auto, default) or the generic step (the baseline)",
    )
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(args.devices)
    rows = []
    for P in (int(p) for p in args.populations.split(",")):
        dt = from_dict({}).sim.dt
        steps = max(200, int(args.budget / P))
        H = steps * dt
        # uniform RK4 at dt: µs per RK4 chromosome-step (the default multirate grid mixes SRK4 and QSRK5 steps)
        cfg = from_dict(
            {"task": {"duration": H, "eval_window": H}, "sim": {"kernel": args.kernel, "policy": "uniform"}}
        )
        ev, run = _common.timed_evaluation(cfg, P)
        rows.append(
            {
                "population": P,
                "steps": steps,
                "compile_s": ev.compile_s,
                "run_s": run,
                "us_per_step": 1e6 * run / steps,
                "us_per_chromosome_step": 1e6 * run / (steps * P),
            }
        )
        print(
            f"P={P:5d}  {rows[-1]['us_per_chromosome_step']:8.3f} us/chrom-step  "
            f"{rows[-1]['us_per_step']:9.1f} us/step  compile {ev.compile_s:.1f} s",
            flush=True,
        )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        P = [r["population"] for r in rows]
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.loglog(P, [r["us_per_chromosome_step"] for r in rows], "o-")
        ax.set(
            xlabel="population",
            ylabel="µs per chromosome-step",
            title="jaxuw evaluator scaling (RK4, float64)",
        )
        ax.grid(alpha=0.3, which="both")
        fig.savefig(args.plot, dpi=130, bbox_inches="tight")
        print(f"wrote {args.plot}")
    _common.write_json(args.json, {"rows": rows})


if __name__ == "__main__":
    main()
