"""This checkout against another git revision, side by side: the rollout's cost per step and the
default ``jaxuw tune``'s wall time.

    python benchmarks/revision_ab.py [--baseline REV] [--batches 1,4,8] [--repeat 5] [--duration 60]
                                     [--tunes 2] [--config FILE.toml] [--json FILE]
    python benchmarks/revision_ab.py --baseline REV --json benchmarks/revision_ab.json   # the committed results

``--baseline`` (default ``HEAD``) is checked out into a temporary git worktree. Per step: two worker
processes, one importing each tree's ``jaxuw`` (with the CLI's XLA options, one host device), each
holding ``jit(vmap(rollout_metrics))`` of the default configuration (the paper's 60-s scenario on the
default multirate grid) for every batch size, called alternately ``--repeat`` times on the same
random gains from the GA box, so that the machine's drift hits both alike; reported: µs per step of
the batch (minimum and median), compile time apart, and the largest relative fitness difference
between the two trees. Then ``--tunes`` rounds of ``jaxuw tune`` with the paper's defaults from
each tree in turn, each with an empty program cache (cold: compile + run). ``--config FILE.toml``
(e.g. ``examples/digital.toml``, the sampled loop: a "step" is then one sample) replaces the paper's
defaults in both, the duration and window set as above. Needs a git checkout.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import _common


def worker(args):
    sys.path.insert(0, os.environ["JAXUW_AB_TREE"])  # this worker's tree first (_common put this checkout's)
    from jaxuw.run import xla_setup

    xla_setup.configure(1)
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    import jaxuw
    from jaxuw.config import from_dict
    from jaxuw.sim.rollout import rollout_metrics, steps_per_rollout
    from jaxuw.sim.simulate import as_arrays

    data = {}
    if args.config:
        data = jaxuw.load_toml(args.config, "--config")  # the top-level name: every tree has it
    window = {"duration": args.duration, "eval_window": min(10.0, args.duration / 2)}
    cfg = from_dict({**data, "task": {**data.get("task", {}), **window}})
    F = jax.numpy.float64
    plant, task = as_arrays(cfg.plant, F), as_arrays(cfg.task, F)
    if cfg.controller.sampled:
        n = int(round(cfg.task.duration * cfg.controller.rate_hz))  # samples
    else:
        n = steps_per_rollout(cfg.task, cfg.sim)
    fn = jax.jit(jax.vmap(lambda g: rollout_metrics(g, plant, task, cfg.controller, cfg.sim)))
    progs, gains = {}, {}
    for b in (int(x) for x in args.batches.split(",")):
        v = np.random.default_rng(0).integers(1, 512, size=(b, 7)).astype(float)
        gains[b] = as_arrays(
            jaxuw.Gains(K1=v[:, 0], K2=v[:, 1], psi=v[:, 2], gamma=v[:, 3:5] / 512.0, mu=v[:, 5], B=v[:, 6]),
            F,
        )
        t0 = time.perf_counter()
        progs[b] = fn.lower(gains[b]).compile()
        compile_s = time.perf_counter() - t0
        fit = np.asarray(progs[b](gains[b]).fitness)
        print(
            json.dumps(
                {
                    "batch": b,
                    "steps": n,
                    "compile_s": compile_s,
                    "fitness": fit.tolist(),
                    "xla_flags": os.environ.get("XLA_FLAGS", ""),
                    "package": jaxuw.__file__,
                }
            ),
            flush=True,
        )
    for line in sys.stdin:
        b = int(line)
        t0 = time.perf_counter()
        progs[b](gains[b]).fitness.block_until_ready()
        print(time.perf_counter() - t0, flush=True)


def tune_once(tree, out_root, config=None):
    """Wall time of ``jaxuw tune`` (paper defaults, or ``--config``; empty cache) with ``tree``'s package;
    (s, best line)."""
    out = tempfile.mkdtemp(dir=out_root)
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
    env.update(PYTHONPATH=tree, JAXUW_CACHE_DIR=os.path.join(out, "cache"))
    code = "import sys; from jaxuw.cli import main; sys.exit(main())"
    t0 = time.perf_counter()
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            code,
            "tune",
            *(["--config", os.path.abspath(config)] if config else []),
            "--out",
            os.path.join(out, "run"),
            "--no-progress",
        ],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"revision_ab: jaxuw tune failed in {tree}:\n{r.stderr[-2000:]}")
    with open(os.path.join(out, "run", "best.json")) as fh:
        best = json.load(fh)
    return wall, best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default="HEAD")
    ap.add_argument("--batches", default="1,4,8")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--tunes", type=int, default=2)
    ap.add_argument("--config", help="a configuration file instead of the paper's defaults")
    ap.add_argument("--json")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    import numpy as np

    with _common.baseline_tree(args.baseline, "revision_ab") as (base, tmp):
        trees = {"this": _common.ROOT, args.baseline: base}
        batches = [int(x) for x in args.batches.split(",")]
        cmd = [
            sys.executable,
            os.path.abspath(__file__),
            "--worker",
            "--duration",
            str(args.duration),
            "--batches",
            args.batches,
            *(["--config", os.path.abspath(args.config)] if args.config else []),
        ]
        procs, info = {}, {}
        for name, tree in trees.items():  # one after the other: compilation is timed alone
            env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
            env["PYTHONPATH"] = env["JAXUW_AB_TREE"] = tree
            procs[name] = subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=tree
            )
            info[name] = {}
            for _ in batches:
                row = json.loads(procs[name].stdout.readline())
                if not row["package"].startswith(os.path.realpath(tree)):
                    sys.exit(
                        f"revision_ab: the {name} worker imported {row['package']}, not {tree}'s package"
                    )
                info[name][row["batch"]] = row
        times = _common.alternate_workers(procs, batches, args.repeat)
        rows = []
        for b in batches:
            n = info["this"][b]["steps"]
            fa, fb = (np.asarray(info[k][b]["fitness"]) for k in trees)
            ok = np.isfinite(fa) & np.isfinite(fb)
            row = {
                "batch": b,
                "steps": n,
                "max_rel_fitness_diff": float(np.max(np.abs(fa[ok] / fb[ok] - 1), initial=0.0)),
                "same_divergence": bool(np.array_equal(np.isfinite(fa), np.isfinite(fb))),
            }
            for name in trees:
                row[name] = {
                    "us_per_step_min": 1e6 * min(times[name][b]) / n,
                    "us_per_step_median": 1e6 * float(np.median(times[name][b])) / n,
                    "compile_s": info[name][b]["compile_s"],
                }
            rows.append(row)
            a, z = row["this"], row[args.baseline]
            print(
                f"batch {b:2d}: this {a['us_per_step_min']:7.2f} µs/step (median {a['us_per_step_median']:.2f}, "
                f"compile {a['compile_s']:.1f} s) | {args.baseline} {z['us_per_step_min']:7.2f} (median "
                f"{z['us_per_step_median']:.2f}, compile {z['compile_s']:.1f} s) | ratio "
                f"{a['us_per_step_min'] / z['us_per_step_min']:.3f} | fitness max rel. diff "
                f"{row['max_rel_fitness_diff']:.1e}",
                flush=True,
            )
        tunes = {name: [] for name in trees}
        for _ in range(args.tunes):
            for name, tree in trees.items():
                wall, best = tune_once(tree, tmp, args.config)
                tunes[name].append(
                    {"wall_s": wall, "best_fitness": best.get("fitness"), "best_genes": best.get("genes")}
                )
                print(
                    f"tune ({name}): {wall:.1f} s, best fitness {best.get('fitness')}, genes {best.get('genes')}",
                    flush=True,
                )
        _common.write_json(
            args.json,
            {
                "rows": rows,
                "tunes": tunes,
                "baseline": args.baseline,
                "duration": args.duration,
                "repeat": args.repeat,
                "config": args.config,
            },
        )


if __name__ == "__main__":
    main()
