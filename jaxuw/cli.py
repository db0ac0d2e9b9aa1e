"""Command line: ``jaxuw simulate | tune | compare | plot``.

Every user error (bad flag, bad value, malformed config, unwritable output) ends with one line on
stderr, ``jaxuw <command>: error: <field>: <what is allowed> (got …)``, and exit code 2, before
anything is computed or written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import Any, Dict, List, Optional

from jaxuw.config import ConfigError, apply_set, from_dict, load_toml, parse_assignments

EXIT_USAGE = 2

# flags that set a config field: the error message names both
FLAG_FIELDS = {
    "task.duration": "--duration",
    "sim.dt": "--dt",
    "controller.do_error": "--do-error",
    "controller.kind": "--controller",
    "ga.population": "--population",
    "ga.generations": "--generations",
    "ga.mutation": "--mutation",
    "ga.seed": "--seed",
    "sim.devices": "--devices",
}


class UsageError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message):
        raise UsageError(message)


def _add_config_args(p: argparse.ArgumentParser, do_error=True):
    p.add_argument("--config", metavar="FILE.toml", help="configuration file (see README: Configuration)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override one config field, e.g. --set plant.cd=1.0 (repeatable)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds (task.duration, default 60)")
    p.add_argument("--dt", type=float, metavar="S", help="integration step (sim.dt, default 0.0001)")
    if do_error:
        p.add_argument("--do-error", choices=("paper", "drag"),
                       help="DO-error reference (controller.do_error, default paper: eq. 15; drag: f̂_T − f_dis)")


def build_parser() -> Parser:
    from jaxuw._version import __version__

    p = Parser(prog="jaxuw", description=(
        "Simulate and tune an adaptive RBF neural-network controller with a disturbance observer for an "
        "underwater robot arm (the paper's 2-link arm by default, any n-link arm by configuration), against "
        "Morison drag from a stepping water current. Tuners: the paper's Gray-coded GA (default), random "
        "search, CMA-ES, gradient. Every command takes --config/--set; see README.md."))
    p.add_argument("--version", action="version", version=f"jaxuw {__version__}")
    sub = p.add_subparsers(dest="command", metavar="{simulate,tune,compare,plot}", parser_class=Parser, required=True)

    s = sub.add_parser("simulate", help="simulate one controller and report its metrics",
                       description="Simulate one controller (nn-do with preset or given gains, or pd) on the scenario "
                                   "and print its metrics; with --out also write metrics.json and trace.npz.")
    _add_config_args(s)
    s.add_argument("--controller", choices=("nn-do", "pd"), help="controller (default nn-do)")
    s.add_argument("--gains", metavar="PRESET|K1=…,…",
                   help="paper-ga (default), paper-manual, or NAME=VALUE pairs among "
                        "K1,K2,psi,gamma1,gamma2,mu,B (unnamed gains keep their paper-ga values)")
    s.add_argument("--pd-gains", metavar="Kp=…,Kv=…", help="PD gains (default Kp=70,Kv=30)")
    s.add_argument("--out", metavar="DIR", help="write DIR/metrics.json and DIR/trace.npz (DIR new or empty)")
    s.add_argument("--force", action="store_true", help="write into a non-empty --out (same-named files are replaced)")
    s.add_argument("--conditioning", action="store_true",
                   help="also measure the fitness spread under ±1e-12 rad changes of phi(0) (uniform fine "
                        "step; 2n+1 extra runs): is the fitness trustworthy to its digits?")

    t = sub.add_parser("tune", help="tune the seven gains with the Gray-coded GA",
                       description="Tune the controller's gains (the paper's GA by default). The run directory gets "
                                   "config.toml, checkpoint.npz, best.json, history.csv, population.npz and "
                                   "timing.json, written atomically after every generation; --resume continues it.")
    _add_config_args(t)
    t.add_argument("--population", type=int, metavar="P", help="chromosomes per generation (ga.population, 16)")
    t.add_argument("--generations", type=int, metavar="G", help="evaluated generations (ga.generations, 50)")
    t.add_argument("--mutation", type=float, metavar="p", help="mutation probability (ga.mutation, 0.25)")
    t.add_argument("--seed", type=int, metavar="S", help="random seed (ga.seed, 0)")
    t.add_argument("--devices", type=int, metavar="N", help="devices to shard the population over (sim.devices; 0 = all)")
    t.add_argument("--out", metavar="DIR", help="run directory (default: a fresh runs/tune-YYYYmmdd-HHMMSS)")
    t.add_argument("--resume", nargs="?", const=True, default=None, metavar="DIR",
                   help="continue the interrupted run in DIR (or in --out)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--method", choices=("ga", "random", "cmaes", "gradient"), default="ga",
                   help="tuner (default ga, the paper's; README: Other tuners): P candidates x G iterations each")
    t.add_argument("--scenarios", metavar="FILE.toml",
                   help="robust tuning: fitness aggregated over this scenario set (README: Robust tuning)")
    t.add_argument("--aggregate", metavar="worst|mean|qNN",
                   help="how to combine the scenarios' fitness (default: the file's, else worst)")
    t.add_argument("--stop-after", type=int, metavar="K",
                   help="evaluate at most K generations now, then stop resumably (continue with --resume)")
    t.add_argument("--seeds", type=int, metavar="N",
                   help="N independent GAs (seeds ga.seed … ga.seed+N-1) in lock-step, one compiled call per "
                        "generation: DIR/seed-K/ each, DIR/seeds.csv, DIR/seeds.png (README: Many seeds)")
    d = t.add_argument_group("multi-process (jax.distributed; README: Scaling out)")
    d.add_argument("--coordinator", metavar="HOST:PORT", help="coordinator address (env JAXUW_COORDINATOR)")
    d.add_argument("--num-processes", type=int, metavar="N", help="number of processes (env JAXUW_NUM_PROCESSES)")
    d.add_argument("--process-id", type=int, metavar="I", help="this process, 0..N-1 (env JAXUW_PROCESS_ID)")
    d.add_argument("--distributed", action="store_true",
                   help="join a multi-process run described by the environment (JAXUW_* or the cluster's, e.g. Slurm)")

    c = sub.add_parser("compare", help="GA-tuned vs paper-manual vs PD on one scenario, with the paper's figures",
                       description="Simulate GA-tuned (paper-GA or --gains-file), paper-manual and PD gains on one "
                                   "scenario and write comparison.json, comparison.md and the paper's figures "
                                   "(Figs. 5, 6, 7–8, 9–10, 11, 12, 14, 15–16) as PNG and PDF.")
    _add_config_args(c)
    c.add_argument("--gains-file", metavar="RUN/best.json", action="append", default=[],
                   help="GA-tuned gains from a tune run (default: the paper's GA gains); "
                        "with --scenarios, repeat it to compare several runs")
    c.add_argument("--scenarios", metavar="FILE.toml",
                   help="fitness distribution over a (held-out) scenario set instead of one scenario")
    c.add_argument("--out", metavar="DIR", help="output folder, new or empty (default: a fresh runs/compare-YYYYmmdd-HHMMSS)")
    c.add_argument("--force", action="store_true", help="write into a non-empty --out (same-named files are replaced)")

    pl = sub.add_parser("plot", help="redraw a tune run's figures without re-running the GA",
                        description="Redraw a tune run's figures from its files: GA convergence (Fig. 6) and, "
                                    "simulating the run's best gains once, Figs. 7–8, 9–10 and 11 (PNG and PDF).")
    pl.add_argument("run_dir", metavar="RUN_DIR")
    pl.add_argument("--out", metavar="DIR", help="figure folder (default RUN_DIR/figures)")
    return p


def _config_data(args) -> Dict:
    data = load_toml(args.config) if args.config else {}
    for a in args.set:
        apply_set(data, a)

    def put(section, key, value):
        if value is not None:
            data.setdefault(section, {})[key] = value

    put("task", "duration", args.duration)
    put("sim", "dt", args.dt)
    put("controller", "do_error", getattr(args, "do_error", None))
    return data


def _flagged(msg: str, used: List[str]) -> str:
    field = msg.split(":", 1)[0]
    flag = FLAG_FIELDS.get(field)
    if flag and any(a == flag or a.startswith(flag + "=") for a in used):
        return f"{flag} ({field}):{msg.split(':', 1)[1]}"
    return msg


def _prepare_out(path: str, what: str = "--out", force: Optional[bool] = None) -> None:
    """Create ``path`` and check that it can be written, before any work is done. With ``force``
    False, a non-empty folder is refused (its files would mix with the new ones); None: no check."""
    import tempfile

    if force is False and os.path.isdir(path) and os.listdir(path):
        raise ConfigError(f"{what}: {path!r} is not empty (an earlier run's files would stay beside the new ones); "
                          "choose a new folder or add --force")
    try:
        os.makedirs(path, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise ConfigError(f"{what}: cannot write to {path!r}: {exc.strerror or exc}") from None


# ------------------------------------------------------------------------------------ simulate
def cmd_simulate(args) -> int:
    from jaxuw.params import GAIN_PRESETS
    from jaxuw.config import parse_gains, parse_pd_gains

    data = _config_data(args)
    if args.controller:
        data.setdefault("controller", {})["kind"] = args.controller
    cfg = from_dict(data)
    if args.gains and cfg.controller.kind == "pd":
        raise ConfigError("--gains: sets the nn-do gains; the pd controller takes --pd-gains Kp=…,Kv=…")
    if args.gains:
        if args.gains in GAIN_PRESETS:
            cfg = cfg.replace(gains=GAIN_PRESETS[args.gains])
        elif "=" in args.gains:
            cfg = cfg.replace(gains=parse_gains(parse_assignments(args.gains, "--gains"), GAIN_PRESETS["paper-ga"],
                                                what="--gains", n_links=len(cfg.plant.m_dry)))
        else:
            raise ConfigError(f"--gains: must be paper-ga, paper-manual or NAME=VALUE pairs (got {args.gains!r})")
    if args.pd_gains:
        cfg = cfg.replace(pd_gains=parse_pd_gains(parse_assignments(args.pd_gains, "--pd-gains")))
    cfg = from_dict({}, base=cfg)  # validate the result once more
    if args.out:
        _prepare_out(args.out, force=args.force)


    from jaxuw.io import atomic_savez, atomic_write_json
    from jaxuw.simulate import simulate

    if cfg.controller.kind == "nn-do":
        from jaxuw.ga import design_violations

        bad = design_violations(cfg.gains)
        if bad:  # a legitimate experiment: warn, keep running
            print(f"jaxuw simulate: warning: the gains violate the paper's design conditions (eq. 55): "
                  f"{', '.join(bad)}", file=sys.stderr)
    if args.conditioning and cfg.controller.kind != "nn-do":
        raise ConfigError("--conditioning: measures the nn-do fitness; the pd controller has no gains to tune")
    t0 = time.perf_counter()
    res = simulate(config=cfg, trace=bool(args.out))
    if args.conditioning:
        from jaxuw.conditioning import fitness_spread
        from jaxuw.simulate import stack_gains

        spread = fitness_spread(stack_gains([cfg.gains]), cfg)
        res.metrics["conditioning"] = {"delta_rad": spread["delta"], "spread": float(spread["spread"][0]),
                                       "grid": "uniform", "fitness": [float(v) for v in spread["fitness"][0]]}
    wall = time.perf_counter() - t0
    print(format_summary(res, wall))
    if args.out:
        atomic_savez(os.path.join(args.out, "trace.npz"), **res.trace)
        atomic_write_json(os.path.join(args.out, "metrics.json"), {**res.to_json(), "wall_s": wall})
        print(f"wrote {os.path.join(args.out, 'metrics.json')} and trace.npz")
    return 0


def plain_table(markdown: str) -> str:
    """A Markdown text for the terminal: tables as aligned columns, escaped pipes unescaped."""
    out, block = [], []

    def flush():
        if not block:
            return
        rows = [[c.strip().replace("\\|", "|") for c in _cells(r)] for r in block
                if not set(r.replace("|", "").strip()) <= set("-: ")]
        widths = [max(len(r[i]) for r in rows if i < len(r)) for i in range(max(map(len, rows)))]
        for k, r in enumerate(rows):
            out.append("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
            if k == 0:
                out.append("  ".join("-" * w for w in widths))
        block.clear()

    for line in markdown.splitlines():
        if line.startswith("|"):
            block.append(line)
        else:
            flush()
            out.append(line)
    flush()
    return "\n".join(out)


def _cells(row: str) -> List[str]:
    """Cells of a Markdown table row, splitting on pipes that are not escaped (``\\|``)."""
    inner = row.strip()[1:]
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith("\\|") else inner
    return [c.replace("\x00", "\\|") for c in inner.replace("\\|", "\x00").split("|")]


def _policy_text(sim) -> str:
    if sim.policy == "uniform":
        return "uniform"
    return f"multirate: {sim.coarse_dt:g} s until {sim.switch_margin:g} s before the window"


def format_summary(res, wall: Optional[float] = None) -> str:
    m, cfg = res.metrics, res.config
    g = res.to_json()["gains"]
    lines = [
        f"controller  {cfg.controller.kind}   gains  " + ", ".join(f"{k}={v:g}" for k, v in g.items()),
        f"scenario    {cfg.task.duration:g} s, dt = {cfg.sim.dt:g} s ({_policy_text(cfg.sim)}), {cfg.sim.integrator}, "
        f"{cfg.sim.precision}, "
        f"DO error: {cfg.controller.do_error}",
        f"{'':28s}" + "".join(f"{'link %d' % (j + 1):>12s}" for j in range(len(m["max_abs_e1_last10"]))),
        f"{'max|e1|, last %g s (rad)' % cfg.task.eval_window:28s}" + "".join(f"{v:12.4e}" for v in m["max_abs_e1_last10"]),
        f"{'max|f~_T|, last %g s (N m)' % cfg.task.eval_window:28s}" + "".join(f"{v:12.4e}" for v in m["max_abs_do_error_last10"]),
        f"{'fitness (eq. 40)':28s}{m['fitness']:12.6g}" + ("   DIVERGED" if m["diverged"] else ""),
    ]
    if "conditioning" in m:
        c = m["conditioning"]
        if not math.isfinite(c["spread"]):
            verdict = "a perturbed run diverged"
        else:
            verdict = "well-conditioned" if c["spread"] <= 1e-6 else (
                "digits beyond the spread are noise" if c["spread"] <= 1e-3 else "ILL-CONDITIONED: not converged at any step")
        lines.append(f"{'fitness spread, 1e-12 rad':28s}{c['spread']:12.2e}   ({verdict}; uniform grid)")
    if wall is not None:
        lines.append(f"{'wall time (s)':28s}{wall:12.2f}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ tune
def _start_distributed(args) -> None:
    """``jax.distributed.initialize`` when a flag or ``JAXUW_*`` variable asks for a multi-process run."""
    from jaxuw import distributed

    env = any(os.environ.get(v) for v in (distributed.ENV_COORDINATOR, distributed.ENV_NUM_PROCESSES,
                                            distributed.ENV_PROCESS_ID))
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
        raise ConfigError(f"--coordinator/--num-processes/--process-id: cannot start jax.distributed "
                          f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None


def cmd_tune(args) -> int:
    _start_distributed(args)
    data = _config_data(args)
    for key, val in (("population", args.population), ("generations", args.generations),
                     ("mutation", args.mutation), ("seed", args.seed)):
        if val is not None:
            data.setdefault("ga", {})[key] = val
    if args.devices is not None:
        data.setdefault("sim", {})["devices"] = args.devices
    return run_tune_cli(args, data)


def _run_other_method(args, cfg, out, scenarios, leader) -> int:
    """``jaxuw tune --method random|cmaes|gradient`` (see :mod:`jaxuw.tuners`)."""
    from jaxuw import tuners
    from jaxuw.params import Gains

    res = tuners.run(cfg, args.method, out=out, progress=not args.no_progress, scenarios=scenarios)
    it = next((r["iteration"] for r in res.history if r["best"] == res.best_fitness), len(res.history) - 1)
    print(f"best fitness {res.best_fitness:.6g} ({args.method}, iteration {it}) gains "
          + ", ".join(f"{k}={v:g}" for k, v in Gains.as_dict(res.best_gains).items()))
    print(f"compile {res.compile_s:.1f} s, run {res.run_s:.1f} s, {res.simulations} simulations; wrote {out}")
    return 0


def _scenario_set(text: str, cfg, how: Optional[str]):
    """A scenario set from a file's text (every process parses the same text: no shared files)."""
    import tomllib

    from jaxuw import scenarios as S

    try:
        spec = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"--scenarios: invalid TOML: {exc}") from None
    return S.from_spec(spec, cfg, source=text).with_aggregate(how)


def run_tune_cli(args, data: Dict[str, Any]) -> int:
    """``jaxuw tune``: resolve the configuration and the run directory, run, report."""
    import numpy as np

    from jaxuw.config import to_dict
    from jaxuw.distributed import is_leader, on_leader
    from jaxuw.params import Gains
    from jaxuw.rundir import CHECKPOINT, _saved_scenarios, check_run_dir, default_run_dir
    from jaxuw.tune import check_tunable, tune

    resume = args.resume is not None
    out = args.resume if isinstance(args.resume, str) else args.out
    if isinstance(args.resume, str) and args.out and os.path.abspath(args.out) != os.path.abspath(args.resume):
        raise ConfigError(f"--resume: names {args.resume!r} but --out names {args.out!r}; give one directory")
    if resume and out is None:
        raise ConfigError("--resume: name the run directory (--resume DIR or --out DIR --resume)")
    if args.stop_after is not None and args.stop_after < 1:
        raise ConfigError(f"--stop-after: must be an integer >= 1 (got {args.stop_after})")
    from jaxuw import seeds as SEEDS

    n_seeds = None if args.seeds is None else SEEDS.check_seeds(args.seeds)
    if resume and n_seeds is None and os.path.isdir(out) and SEEDS.saved_seeds(out):
        n_seeds = len(SEEDS.saved_seeds(out))  # a multi-seed run resumes every seed
    if n_seeds is not None and args.method != "ga":
        raise ConfigError(f"--seeds: runs the ga method only (got --method {args.method})")
    if args.method != "ga":
        from jaxuw.distributed import process_count
        from jaxuw.extras import require

        for method, module in (("cmaes", "cma"), ("gradient", "optax")):
            if args.method == method:
                require(module, f"--method {method}")  # before anything is written

        for flag, given in (("--resume", resume), ("--stop-after", args.stop_after is not None),
                            ("multi-process", process_count() > 1),
                            ("--scenarios", args.method == "gradient" and args.scenarios is not None)):
            if given:
                raise ConfigError(f"--method: {args.method} does not support {flag} (the ga method does)")

    def prepare():  # on process 0 only (the one that owns the files); its errors reach every process
        base = {}
        if resume and os.path.exists(os.path.join(out, "config.toml")):
            # resume on top of the run's own configuration: flags given now must agree with it
            base = to_dict(from_dict(load_toml(os.path.join(out, "config.toml"), "--resume")))
        cfg = from_dict(data, base=from_dict(base))
        check_tunable(cfg)
        run_dir = out or default_run_dir()
        if n_seeds is None:
            ck = check_run_dir(run_dir, resume, cfg)
        else:
            if cfg.ga.seed + n_seeds - 1 >= 2**63:
                raise ConfigError(f"--seeds: ga.seed + N - 1 must be below 2^63 (got {cfg.ga.seed} + {n_seeds} - 1)")
            ck = SEEDS.check_seeds_dir(run_dir, resume, SEEDS.seed_configs(cfg, n_seeds))[0]
        sc_text, sc_path, saved_aggregate = None, args.scenarios, None
        if sc_path is None and resume and os.path.exists(os.path.join(run_dir, "scenarios.toml")):
            sc_path = os.path.join(run_dir, "scenarios.toml")  # a robust run resumes on its own set
        saved = _saved_scenarios(ck) if ck else ""
        if saved:
            saved_aggregate = json.loads(saved)["aggregate"]
        if sc_path is not None:
            load_toml(sc_path, "--scenarios")  # one-line errors for a missing or malformed file
            with open(sc_path, encoding="utf-8") as fh:
                sc_text = fh.read()
            _scenario_set(sc_text, cfg, args.aggregate or saved_aggregate)  # validated before writing
        elif args.aggregate is not None:
            raise ConfigError("--aggregate: needs --scenarios FILE.toml")
        _prepare_out(run_dir)
        return {"base": base, "out": run_dir, "scenarios": sc_text, "aggregate": args.aggregate or saved_aggregate}

    prepared = on_leader(prepare)
    cfg, out = from_dict(data, base=from_dict(prepared["base"])), prepared["out"]
    check_tunable(cfg)
    scenarios = None
    if prepared["scenarios"] is not None:
        scenarios = _scenario_set(prepared["scenarios"], cfg, prepared["aggregate"])
    leader = is_leader()
    if args.method != "ga":
        return _run_other_method(args, cfg, out, scenarios, leader)
    import signal

    terminated = []

    def on_sigterm(signum, frame):  # Slurm's time limit: finish and checkpoint the running generation
        terminated.append(signum)
        print("\nSIGTERM: stopping after the running generation's checkpoint", file=sys.stderr)

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        if n_seeds is not None:
            seeds_res = SEEDS.tune_seeds(cfg, n_seeds, out=out, resume=resume, progress=not args.no_progress,
                                         stop_after=args.stop_after, scenarios=scenarios,
                                         callback=lambda generation, rows: bool(terminated))
            res = seeds_res.results[0]
        else:
            res = tune(cfg, out=out, resume=resume, progress=not args.no_progress and leader,
                       stop_after=args.stop_after, scenarios=scenarios, callback=lambda report: bool(terminated))
    except KeyboardInterrupt:
        done = 0
        ck = os.path.join(out if n_seeds is None else SEEDS.seed_dir(out, cfg.ga.seed), CHECKPOINT)
        if os.path.exists(ck):
            with np.load(ck) as z:
                done = len(z["populations"])
        print(f"\ninterrupted after {done} generation(s); checkpoint in {out}; "
              f"continue with: jaxuw tune --resume {out}", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    if terminated:
        print(f"terminated after {len(res.populations)} of {cfg.ga.generations} generation(s); checkpoint in {out}; "
              f"continue with: jaxuw tune --resume {out}", file=sys.stderr)
        return 143
    if not leader:
        return 0
    if n_seeds is not None:
        if resume and seeds_res.complete and seeds_res.n_evaluations == 0:
            print(f"{out}: already complete ({n_seeds} seeds × {cfg.ga.generations} generations); nothing to do")
        print(SEEDS.report(seeds_res))
        if not seeds_res.complete:
            print(f"stopped after {len(res.populations)} of {cfg.ga.generations} generations (--stop-after); "
                  f"continue with: jaxuw tune --resume {out}")
        return 0
    if resume and res.complete and res.n_evaluations == 0:
        print(f"{out}: already complete ({len(res.populations)}/{cfg.ga.generations} generations); nothing to do")
    robust = f" ({scenarios.aggregate} over {scenarios.size} scenarios)" if scenarios else ""
    print(f"best fitness{robust} {res.best_fitness:.6g} (generation {res.best_generation}) gains "
          + ", ".join(f"{k}={v:g}" for k, v in Gains.as_dict(res.best_gains).items()))
    print(f"compile {res.compile_s:.1f} s, run {res.run_s:.1f} s, {res.n_evaluations} simulations; wrote {out}")
    if not res.complete:
        print(f"stopped after {len(res.populations)} of {cfg.ga.generations} generations (--stop-after); "
              f"continue with: jaxuw tune --resume {out}")
    return 0



# ------------------------------------------------------------------------------------ compare, plot
def cmd_compare(args) -> int:
    from jaxuw.extras import require

    require("matplotlib", "jaxuw compare")  # the figures; before anything is written
    from jaxuw.compare import comparison_markdown, compare, load_best_gains, load_run_config, read_history
    from jaxuw.rundir import default_run_dir

    from jaxuw.simulate import make_config

    base, history = None, None
    if len(args.gains_file) > 1 and not args.scenarios:
        raise ConfigError("--gains-file: give one file (several only with --scenarios)")
    gains_files = args.gains_file
    gains = load_best_gains(gains_files[0]) if gains_files else None
    if gains_files:
        run_dir = os.path.dirname(os.path.abspath(gains_files[0]))
        history = read_history(run_dir)
        if os.path.exists(os.path.join(run_dir, "config.toml")):
            base = load_run_config(run_dir)  # compare on the scenario the gains were tuned on
            print(f"scenario from {os.path.join(run_dir, 'config.toml')} (any --config/--set/--duration/--dt "
                  "given override it)")
    cfg = from_dict(_config_data(args), base=base)
    if args.scenarios:
        return _compare_scenarios(args, cfg)
    if gains is not None:
        make_config(gains, config=cfg)  # invalid gains are reported before anything is written
    out = args.out or default_run_dir(prefix="compare")
    _prepare_out(out, force=args.force)
    res = compare(cfg, ga_gains=gains, out=out, history=history)
    print(plain_table(comparison_markdown(res["rows"], cfg)))
    print(f"wrote {len(res['files'])} files to {out}")
    return 0


def _compare_scenarios(args, cfg) -> int:
    """``jaxuw compare --scenarios``: paper-GA, paper-manual and every --gains-file over a scenario set."""
    from jaxuw import scenarios as S
    from jaxuw.compare import compare_scenarios, load_best_gains, scenarios_markdown
    from jaxuw.params import PAPER_GA, PAPER_MANUAL
    from jaxuw.simulate import make_config
    from jaxuw.rundir import default_run_dir

    sc = S.load(args.scenarios, cfg)
    # the paper's presets have one γ per link of the 2-link arm
    controllers = {"paper-GA": PAPER_GA, "paper-manual": PAPER_MANUAL} if len(cfg.plant.m_dry) == 2 else {}
    if not controllers and not args.gains_file:
        raise ConfigError(f"--gains-file: needed for a {len(cfg.plant.m_dry)}-link arm (the paper's gains are 2-link)")
    for path in args.gains_file:
        label = os.path.basename(os.path.dirname(os.path.abspath(path))) or path
        while label in controllers:
            label += "'"
        controllers[label] = load_best_gains(path)
        make_config(controllers[label], config=cfg)
    out = args.out or default_run_dir(prefix="compare")
    _prepare_out(out, force=args.force)
    res = compare_scenarios(cfg, sc, controllers, out=out)
    print(plain_table(scenarios_markdown(res["rows"], cfg, sc.size, os.path.basename(args.scenarios))))
    print(f"wrote {len(res['files'])} files to {out}")
    return 0


def cmd_plot(args) -> int:
    from jaxuw.extras import require

    require("matplotlib", "jaxuw plot")
    from jaxuw.compare import load_best_gains, load_run_config, plot_run

    if not os.path.isdir(args.run_dir):
        raise ConfigError(f"RUN_DIR: no such folder {args.run_dir!r}")
    if os.path.exists(os.path.join(args.run_dir, "seeds.json")) and not os.path.exists(os.path.join(args.run_dir, "best.json")):
        raise ConfigError(f"RUN_DIR: {args.run_dir!r} is a multi-seed run (tune --seeds): plot one seed with "
                          f"jaxuw plot {os.path.join(args.run_dir, 'seed-K')}; {os.path.join(args.run_dir, 'seeds.png')} shows every seed")
    load_run_config(args.run_dir)  # clear errors before any work or output
    load_best_gains(os.path.join(args.run_dir, "best.json"), "RUN_DIR")
    out = args.out or os.path.join(args.run_dir, "figures")
    _prepare_out(out)
    files = plot_run(args.run_dir, out)
    print(f"wrote {len(files)} files to {out}")
    return 0


COMMANDS = {"simulate": cmd_simulate, "tune": cmd_tune, "compare": cmd_compare, "plot": cmd_plot}


def _usable_cores() -> int:
    """The cores this process may run on (its CPU affinity: what Slurm's --cpus-per-task grants)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover  (not Linux)
        return os.cpu_count() or 1


def _expose_cpu_cores() -> None:
    """Give this process one JAX host device per CPU core (before JAX starts), so that a
    population can be sharded over the cores. The CLI owns its process; the library never does this."""
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", max(1, _usable_cores()))
    except Exception:  # pragma: no cover  (backend already initialised, or an older JAX)
        pass


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    _expose_cpu_cores()
    parser = build_parser()
    cmd = next((a for a in argv if not a.startswith("-")), None)
    try:
        if not argv:
            parser.print_usage(sys.stderr)
            print("jaxuw: error: name a command (simulate, tune, compare, plot); jaxuw --help explains each",
                  file=sys.stderr)
            return EXIT_USAGE
        args = parser.parse_args(argv)
        from jaxuw import compile_cache

        compile_cache.enable()  # JAXUW_COMPILE_CACHE=0 turns it off
        return COMMANDS[args.command](args)
    except UsageError as exc:
        print(f"{'jaxuw ' + cmd if cmd in COMMANDS else 'jaxuw'}: error: {exc}", file=sys.stderr)
    except ConfigError as exc:
        print(f"{'jaxuw ' + cmd if cmd in COMMANDS else 'jaxuw'}: error: {_flagged(str(exc), argv)}", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
