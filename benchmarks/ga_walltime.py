"""Wall time of the paper's GA through ``jaxuw.tune`` (the code path of ``jaxuw tune``).

    python benchmarks/ga_walltime.py                  # 16 × 50 generations, 60-s simulations, default dt
    python benchmarks/ga_walltime.py --quick          # 16 × 3 generations, 10-s simulations
    python benchmarks/ga_walltime.py --json FILE      # also write the figures as JSON
    python benchmarks/ga_walltime.py --versus examples/digital.toml --repeat 2 --json benchmarks/ga_walltime_digital.json
                                                      # the default GA and the same GA on that config, alternately
                                                      # (the committed results, docs/performance.md)

Reports compile time and run time separately, simulations per second, chromosome-steps per second
and simulated seconds per wall second. ``--versus`` runs the default and the given configuration's GA
in turn in one process (each compiling its own programs: a library process has no persistent program cache), so
that the machine's drift hits both alike, and reports the ratio of their wall times.
"""

import argparse
import tempfile
import time

import _common  # noqa: F401

import jaxuw
from jaxuw.config import from_dict
from jaxuw.sim.rollout import steps_per_rollout


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--dt", type=float, help="sim.dt, the reference (uniform-policy) step (default: jaxuw's)")
    ap.add_argument(
        "--devices", type=int, default=2, help="host devices (CPU cores) to shard over; default 2"
    )
    ap.add_argument(
        "--versus", metavar="TOML", help="also run this configuration's GA, alternately with the default"
    )
    ap.add_argument("--repeat", type=int, default=1, help="with --versus: runs of each, alternating")
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(args.devices)
    if args.versus:
        return versus(args)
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
        "population": cfg.ga.population,
        "generations": cfg.ga.generations,
        "duration_s": cfg.task.duration,
        "dt_s": cfg.sim.dt,
        "grid": cfg.sim.describe(),
        "dtype": cfg.sim.precision,
        "compile_s": res.compile_s,
        "run_s": res.run_s,
        "total_s": total,
        "simulations": res.n_evaluations,
        "simulations_per_s": res.n_evaluations / res.run_s,
        "chromosome_steps_per_s": res.n_evaluations * steps / res.run_s,
        "us_per_chromosome_step": 1e6 * res.run_s / (res.n_evaluations * steps),
        "simulated_s_per_wall_s": res.n_evaluations * cfg.task.duration / res.run_s,
        "best_fitness": res.best_fitness,
        "best_gains": jaxuw.Gains.as_dict(res.best_gains),
    }
    for k, v in fig.items():
        print(f"{k:26s} {v}")
    _common.write_json(args.json, fig)


def _tune(cfg):
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        res = jaxuw.tune(cfg, out=out + "/run")
        return res, time.perf_counter() - t0


def versus(args):
    from jaxuw.config.text import load_toml

    quick = {"task": {"duration": 10.0}, "ga": {"generations": 3}} if args.quick else {}
    other = load_toml(args.versus)
    for sec, vals in quick.items():
        other.setdefault(sec, {}).update(vals)
    cfgs = {"default": from_dict(quick), args.versus: from_dict(other)}
    runs = {name: [] for name in cfgs}
    for i in range(args.repeat):
        for name, cfg in cfgs.items():
            res, total = _tune(cfg)
            runs[name].append(
                {
                    "compile_s": res.compile_s,
                    "run_s": res.run_s,
                    "total_s": total,
                    "simulations": res.n_evaluations,
                    "best_fitness": res.best_fitness,
                }
            )
            print(
                f"{name:40s} run {i + 1}: total {total:6.1f} s = compile {res.compile_s:5.1f} s + run "
                f"{res.run_s:5.1f} s, {res.n_evaluations} simulations, best {res.best_fitness:.6g}",
                flush=True,
            )
    a, b = (runs[n] for n in cfgs)
    ratio = {k: [y[k] / x[k] for x, y in zip(a, b)] for k in ("total_s", "run_s", "compile_s")}
    for k, v in ratio.items():
        print(f"{args.versus} / default, {k}: {', '.join(f'{r:.2f}' for r in v)}")
    _common.write_json(args.json, {"versus": args.versus, "runs": runs, "ratio": ratio})


if __name__ == "__main__":
    main()
