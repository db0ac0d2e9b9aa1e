"""``jaxuw tune``: configuration and run directory, the GA (one seed or ``--seeds``), other methods, signals."""

from __future__ import annotations

import json
import os
import sys
from typing import Any

from jaxuw.cli.parser import config_data, prepare_out
from jaxuw.config import ConfigError, from_dict
from jaxuw.config.text import load_toml


def _start_distributed(args) -> None:
    """``jax.distributed.initialize`` when a flag or ``JAXUW_*`` variable asks for a multi-process run."""
    from jaxuw.run import distributed

    env = any(
        os.environ.get(v)
        for v in (distributed.ENV_COORDINATOR, distributed.ENV_NUM_PROCESSES, distributed.ENV_PROCESS_ID)
    )
    flags = (args.coordinator, args.num_processes, args.process_id)
    if not (args.distributed or env or any(f is not None for f in flags)):
        return
    if args.num_processes is not None and args.num_processes < 1:
        raise ConfigError(f"--num-processes: must be an integer >= 1 (got {args.num_processes})")
    if args.process_id is not None and not (0 <= args.process_id < (args.num_processes or 1 << 30)):
        top = f"{args.num_processes - 1}" if args.num_processes else "num-processes - 1"
        raise ConfigError(f"--process-id: must be in [0, {top}] (got {args.process_id})")
    if args.coordinator is not None and ":" not in args.coordinator:
        raise ConfigError(f"--coordinator: must be HOST:PORT (got {args.coordinator!r})")
    try:
        distributed.initialize(*flags)
    except (ValueError, RuntimeError) as exc:
        raise ConfigError(
            f"--coordinator/--num-processes/--process-id: cannot start jax.distributed "
            f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None


def cmd_tune(args) -> int:
    _start_distributed(args)
    data = config_data(args)
    for key, val in (
        ("population", args.population),
        ("generations", args.generations),
        ("mutation", args.mutation),
        ("seed", args.seed),
    ):
        if val is not None:
            data.setdefault("ga", {})[key] = val
    if args.devices is not None:
        data.setdefault("evaluator", {})["devices"] = args.devices
    return run_tune_cli(args, data)


def _scenario_set(text: str, cfg, how: str | None):
    """A scenario set from a file's text (every process parses the same text: no shared files)."""
    import tomllib

    from jaxuw.sim import scenarios as S

    try:
        spec = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"--scenarios: invalid TOML: {exc}") from None
    return S.from_spec(spec, cfg, source=text).with_aggregate(how)


def _run_directory(args) -> tuple[bool, str | None]:
    """(resume, the run directory named by --resume/--out or None), with the flags' own checks."""
    resume = args.resume is not None
    out = args.resume if isinstance(args.resume, str) else args.out
    if (
        isinstance(args.resume, str)
        and args.out
        and os.path.abspath(args.out) != os.path.abspath(args.resume)
    ):
        raise ConfigError(f"--resume: names {args.resume!r} but --out names {args.out!r}; give one directory")
    if resume and out is None:
        raise ConfigError("--resume: name the run directory (--resume DIR or --out DIR --resume)")
    if args.stop_after is not None and args.stop_after < 1:
        raise ConfigError(f"--stop-after: must be an integer >= 1 (got {args.stop_after})")
    return resume, out


def _seed_count(args, resume: bool, out: str | None) -> int | None:
    """The number of GA seeds (``--seeds N``, or a resumed multi-seed run's), else None; checks the
    method against it, and a gradient run's extra and scenarios, before anything is written."""
    from jaxuw.opt import seeds as SEEDS

    n_seeds = None if args.seeds is None else SEEDS.check_seeds(args.seeds)
    on_disk = SEEDS.saved_seeds(out) if resume and n_seeds is None and os.path.isdir(out) else None
    if on_disk:
        n_seeds = len(on_disk)  # a multi-seed run resumes every seed
    if n_seeds is not None and args.method != "ga":
        raise ConfigError(f"--seeds: runs the ga method only (got --method {args.method})")
    if args.method == "gradient":
        from jaxuw.extras import require
        from jaxuw.sim.evaluator import check_program

        require("optax", "--method gradient")
        check_program("surrogate", args.scenarios)
    return n_seeds


def _prepare(args, data, resume: bool, out: str | None, n_seeds: int | None, given_method, built) -> dict:
    """On process 0 only (the one that owns the files; its errors reach every process): the one Config
    of the run (the defaults, a resumed run's own configuration, the file and the flags; built and
    validated once, and kept in ``built["config"]``), the run directory checked and created, the method (a
    resumed run's is its checkpoint's) and the scenario file's text. Returns plain data, so that the
    other processes of a multi-process run build the same Config from it."""
    from jaxuw.config import to_dict
    from jaxuw.opt import seeds as SEEDS
    from jaxuw.opt.tune import check_tunable
    from jaxuw.run.manifest import inspect
    from jaxuw.run.rundir import check_run_dir, default_run_dir, saved_method, saved_scenarios

    base = None
    if resume and n_seeds is None and os.path.isdir(out):
        inspect(out)  # a run directory that fails verification: one line, before any of it is read
    if resume and os.path.exists(os.path.join(out, "config.toml")):
        # resume on top of the run's own configuration: flags given now must agree with it
        base = from_dict(load_toml(os.path.join(out, "config.toml"), "--resume"))
    cfg = built["config"] = from_dict(data, base=base)
    check_tunable(cfg, None if resume else args.method)  # a resumed run's method: its checkpoint's
    run_dir = out or default_run_dir()
    if n_seeds is None:
        ck = check_run_dir(run_dir, resume, cfg)
    else:
        if cfg.ga.seed + n_seeds - 1 >= 2**63:
            raise ConfigError(
                f"--seeds: ga.seed + N - 1 must be below 2^63 (got {cfg.ga.seed} + {n_seeds} - 1)"
            )
        ck = SEEDS.check_seeds_dir(run_dir, resume, SEEDS.seed_configs(cfg, n_seeds))[0]
    method = args.method
    if ck and n_seeds is None:
        method = saved_method(ck)
        if given_method is not None and given_method != method:
            raise ConfigError(
                f"--method: the run in {run_dir!r} was tuned with {method}, not {given_method} "
                f"(resume it without --method, or with --method {method})"
            )
    check_tunable(cfg, method)
    sc_text, sc_path, saved_aggregate = None, args.scenarios, None
    if sc_path is None and resume and os.path.exists(os.path.join(run_dir, "scenarios.toml")):
        sc_path = os.path.join(run_dir, "scenarios.toml")  # a robust run resumes on its own set
    saved = saved_scenarios(ck) if ck else ""
    if saved:
        saved_aggregate = json.loads(saved)["aggregate"]
    if sc_path is not None:
        load_toml(sc_path, "--scenarios")  # one-line errors for a missing or malformed file
        with open(sc_path, encoding="utf-8") as fh:
            sc_text = fh.read()
        _scenario_set(sc_text, cfg, args.aggregate or saved_aggregate)  # validated before writing
    elif args.aggregate is not None:
        raise ConfigError("--aggregate: needs --scenarios FILE.toml")
    prepare_out(run_dir)
    return {
        "config": to_dict(cfg),
        "out": run_dir,
        "scenarios": sc_text,
        "aggregate": args.aggregate or saved_aggregate,
        "method": method,
    }


def _unit(method: str) -> str:
    return "generation(s)" if method == "ga" else "iteration(s)"


def run_tune_cli(args, data: dict[str, Any]) -> int:
    """``jaxuw tune``: resolve the configuration and the run directory, run, report."""
    from jaxuw.run.distributed import is_leader, on_leader

    resume, out = _run_directory(args)
    given_method = args.method
    args.method = args.method or "ga"  # until a resumed run's checkpoint says otherwise (_prepare)
    n_seeds = _seed_count(args, resume, out)
    built = {}  # process 0's Config; the others build theirs from its plain data
    prepared = on_leader(lambda: _prepare(args, data, resume, out, n_seeds, given_method, built))
    args.method, out = prepared["method"], prepared["out"]
    cfg = built.get("config") or from_dict(prepared["config"])
    scenarios = None
    if prepared["scenarios"] is not None:
        scenarios = _scenario_set(prepared["scenarios"], cfg, prepared["aggregate"])
    outcome = _run_until_done_or_signalled(args, cfg, out, scenarios, resume, n_seeds)
    if isinstance(outcome, int):
        return outcome
    res, seeds_res = outcome
    if not is_leader():
        return 0
    if n_seeds is not None:
        _report_seeds(seeds_res, res, out, resume, n_seeds, cfg.ga.generations)
        return 0
    robust = f" ({scenarios.aggregate} over {scenarios.size} scenarios)" if scenarios else ""
    ga = args.method == "ga"
    _report(
        out,
        cfg.ga.generations,
        len(res.history),
        "generations" if ga else "iterations",
        res.n_evaluations,
        res.best_fitness,
        f"generation {res.best_generation}" if ga else f"{args.method}, iteration {res.best_generation}",
        res.best_gains,
        res.compile_s,
        res.run_s,
        robust,
    )
    return 0


def _tune_or_seeds(args, cfg, out, scenarios, resume, n_seeds, stop):
    """One tune, or ``--seeds``' lock-step tunes (and their figure); ``stop()`` true ends it at the next
    iteration's checkpoint. Returns (the result, the seeds' result or ``None``)."""
    from jaxuw.opt import seeds as SEEDS
    from jaxuw.opt.tune import tune
    from jaxuw.report.seeds_figure import write_seeds_figure
    from jaxuw.run.distributed import is_leader

    if n_seeds is None:
        res = tune(
            cfg,
            args.method,
            out=out,
            resume=resume,
            progress=not args.no_progress and is_leader(),
            stop_after=args.stop_after,
            scenarios=scenarios,
            callback=lambda report: stop(),
        )
        return res, None
    seeds_res = SEEDS.tune_seeds(
        cfg,
        n_seeds,
        out=out,
        resume=resume,
        progress=not args.no_progress,
        stop_after=args.stop_after,
        scenarios=scenarios,
        callback=lambda reports: stop(),
    )
    if is_leader() and not stop():
        write_seeds_figure(seeds_res)
    return seeds_res.results[0], seeds_res


def _checkpointed(out: str, cfg, n_seeds) -> int:
    """The iterations the run's checkpoint holds (the first seed's with ``--seeds``; 0 without one)."""
    import numpy as np

    from jaxuw.opt import seeds as SEEDS
    from jaxuw.run.rundir import CHECKPOINT

    ck = os.path.join(out if n_seeds is None else SEEDS.seed_dir(out, cfg.ga.seed), CHECKPOINT)
    if not os.path.exists(ck):
        return 0
    with np.load(ck) as z:
        return len(z["populations"])


def _run_until_done_or_signalled(args, cfg, out, scenarios, resume, n_seeds):
    """Run the method (SIGTERM, and with several processes SIGINT, finish and checkpoint the running
    generation). Returns (result, the seeds' result or None), or the exit code 130 (Ctrl-C) or 143
    (terminated) after one line saying where the checkpoint is and how to continue."""
    import signal

    from jaxuw.run.distributed import process_count

    terminated = []

    def on_sigterm(signum, frame):  # Slurm's time limit: finish and checkpoint the running generation
        terminated.append(signum)
        print(
            f"\n{signal.Signals(signum).name}: stopping after the running generation's checkpoint",
            file=sys.stderr,
        )

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    several = process_count() > 1
    # several processes stop together at a generation boundary (the loop agrees on it), so Ctrl-C to
    # any of them does what SIGTERM does instead of leaving the others waiting for it
    previous_int = signal.signal(signal.SIGINT, on_sigterm) if several else None
    try:
        res, seeds_res = _tune_or_seeds(args, cfg, out, scenarios, resume, n_seeds, lambda: bool(terminated))
    except KeyboardInterrupt:
        print(
            f"\ninterrupted after {_checkpointed(out, cfg, n_seeds)} {_unit(args.method)}; checkpoint in "
            f"{out}; continue with: jaxuw tune --resume {out}",
            file=sys.stderr,
        )
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)
    if several and not terminated and not res.complete and args.stop_after is None:
        terminated.append("peer")  # another process of the run was signalled: all stopped at one boundary
    if terminated:
        print(
            f"terminated after {len(res.history)} of {cfg.ga.generations} {_unit(args.method)}; checkpoint "
            f"in {out}; continue with: jaxuw tune --resume {out}",
            file=sys.stderr,
        )
        return 143
    return res, seeds_res


def _report_seeds(seeds_res, res, out, resume, n_seeds, generations) -> None:
    """The closing lines of ``jaxuw tune --seeds N``."""
    from jaxuw.opt import seeds as SEEDS

    if resume and seeds_res.complete and seeds_res.n_evaluations == 0:
        print(f"{out}: already complete ({n_seeds} seeds × {generations} generations); nothing to do")
    print(SEEDS.report(seeds_res))
    if not seeds_res.complete:
        print(
            f"stopped after {len(res.populations)} of {generations} generations (--stop-after); "
            f"continue with: jaxuw tune --resume {out}"
        )


def _report(out, total, done, unit, n_evaluations, best, where, gains, compile_s, run_s, robust="") -> None:
    """The closing lines of ``jaxuw tune`` (one run, any method)."""
    from jaxuw.config.params import Gains

    unchanged = done >= total and n_evaluations == 0
    if unchanged:
        print(
            f"{out}: already complete ({done}/{total} {unit}); nothing to do (--generations N with N > "
            f"{total} continues it)"
        )
    print(
        f"best fitness{robust} {best:.6g} ({where}) gains "
        + ", ".join(f"{k}={v:g}" for k, v in Gains.as_dict(gains).items())
    )
    if not unchanged:
        print(f"compile {compile_s:.1f} s, run {run_s:.1f} s, {n_evaluations} simulations; wrote {out}")
    if done < total:
        print(
            f"stopped after {done} of {total} {unit} (--stop-after); continue with: jaxuw tune --resume {out}"
        )
    else:
        print(
            f"figures: jaxuw plot {out}   comparison with the paper's gains: jaxuw compare --gains-file {out}/best.json"
        )
