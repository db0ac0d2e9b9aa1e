"""The ``jaxuw`` argument parser, the flag → configuration mapping, and the shared checks."""

from __future__ import annotations

import argparse
import os

from jaxuw.config import ConfigError
from jaxuw.config.text import apply_set, load_toml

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
    "evaluator.devices": "--devices",
}


class UsageError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message):
        raise UsageError(message)


def _add_config_args(p: argparse.ArgumentParser, do_error=True):
    p.add_argument(
        "--config", metavar="FILE.toml", help="configuration file (docs/reference/configuration.md)"
    )
    p.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override one config field, e.g. --set plant.cd=1.0 (repeatable)",
    )
    p.add_argument(
        "--duration", type=float, metavar="S", help="simulated seconds (task.duration, default 60)"
    )
    p.add_argument(
        "--dt",
        type=float,
        metavar="S",
        help="reference step (sim.dt, default 0.0001): the uniform policy's step; the default "
        "multirate grid is sim.coarse_dt and sim.window_dt",
    )
    if do_error:
        p.add_argument(
            "--do-error",
            choices=("paper", "drag"),
            help="DO-error reference (controller.do_error, default paper: eq. 15; drag: f̂_T − f_dis)",
        )


def build_parser() -> Parser:
    from jaxuw._version import __version__

    p = Parser(
        prog="jaxuw",
        description=(
            "Simulate and tune an adaptive RBF neural-network controller with a disturbance observer for an "
            "underwater robot arm (the paper's 2-link arm by default, any n-link arm by configuration), against "
            "Morison drag from a stepping water current. Tuners: the paper's Gray-coded GA (default), random "
            "search, CMA-ES, gradient. Every command takes --config/--set; see docs/guide/."
        ),
    )
    p.add_argument("--version", action="version", version=f"jaxuw {__version__}")
    sub = p.add_subparsers(
        dest="command", metavar="{simulate,tune,compare,plot}", parser_class=Parser, required=True
    )

    s = sub.add_parser(
        "simulate",
        help="simulate one controller and report its metrics",
        description="Simulate one controller (nn-do with preset or given gains, or pd) on the scenario "
        "and print its metrics; with --out also write metrics.json and trace.npz.",
    )
    _add_config_args(s)
    s.add_argument("--controller", choices=("nn-do", "pd"), help="controller (default nn-do)")
    s.add_argument(
        "--gains",
        metavar="PRESET|K1=…,…",
        help="paper-ga (default), paper-manual, or NAME=VALUE pairs among "
        "K1,K2,psi,gamma1,gamma2,mu,B (unnamed gains keep their paper-ga values)",
    )
    s.add_argument("--pd-gains", metavar="Kp=…,Kv=…", help="PD gains (default Kp=70,Kv=30)")
    s.add_argument("--out", metavar="DIR", help="write DIR/metrics.json and DIR/trace.npz (DIR new or empty)")
    s.add_argument(
        "--force", action="store_true", help="write into a non-empty --out (same-named files are replaced)"
    )
    s.add_argument(
        "--conditioning",
        action="store_true",
        help="also measure the fitness spread under ±1e-12 rad changes of phi(0) (uniform fine "
        "step; 2n+1 extra runs): is the fitness trustworthy to its digits?",
    )

    t = sub.add_parser(
        "tune",
        help="tune the seven gains with the Gray-coded GA",
        description="Tune the controller's gains (the paper's GA by default). The run directory gets "
        "config.toml, checkpoint.npz, best.json, history.csv, population.npz and "
        "timing.json, written atomically after every generation; --resume continues it.",
    )
    _add_config_args(t)
    t.add_argument(
        "--population", type=int, metavar="P", help="chromosomes per generation (ga.population, 16)"
    )
    t.add_argument("--generations", type=int, metavar="G", help="evaluated generations (ga.generations, 50)")
    t.add_argument("--mutation", type=float, metavar="p", help="mutation probability (ga.mutation, 0.25)")
    t.add_argument("--seed", type=int, metavar="S", help="random seed (ga.seed, 0)")
    t.add_argument(
        "--devices",
        type=int,
        metavar="N",
        help="devices to shard the population over (evaluator.devices; 0 = all)",
    )
    t.add_argument("--out", metavar="DIR", help="run directory (default: a fresh runs/tune-YYYYmmdd-HHMMSS)")
    t.add_argument(
        "--resume",
        nargs="?",
        const=True,
        default=None,
        metavar="DIR",
        help="continue the interrupted run in DIR (or in --out)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument(
        "--method",
        choices=("ga", "random", "cmaes", "gradient"),
        default=None,
        help="tuner (default ga, the paper's; a --resume continues with the run's own; docs/guide/tune.md"
        "): P candidates x G iterations each",
    )
    t.add_argument(
        "--scenarios",
        metavar="FILE.toml",
        help="robust tuning: fitness aggregated over this scenario set (docs/guide/robust.md)",
    )
    t.add_argument(
        "--aggregate",
        metavar="worst|mean|qNN",
        help="how to combine the scenarios' fitness (default: the file's, else worst)",
    )
    t.add_argument(
        "--stop-after",
        type=int,
        metavar="K",
        help="evaluate at most K generations (iterations) now, then stop resumably (continue with --resume)",
    )
    t.add_argument(
        "--seeds",
        type=int,
        metavar="N",
        help="N independent GAs (seeds ga.seed … ga.seed+N-1) in lock-step, one compiled call per "
        "generation: DIR/seed-K/ each, DIR/seeds.csv, DIR/seeds.png (docs/guide/tune.md)",
    )
    d = t.add_argument_group("multi-process (jax.distributed; docs/guide/scaling.md)")
    d.add_argument("--coordinator", metavar="HOST:PORT", help="coordinator address (env JAXUW_COORDINATOR)")
    d.add_argument(
        "--num-processes", type=int, metavar="N", help="number of processes (env JAXUW_NUM_PROCESSES)"
    )
    d.add_argument("--process-id", type=int, metavar="I", help="this process, 0..N-1 (env JAXUW_PROCESS_ID)")
    d.add_argument(
        "--distributed",
        action="store_true",
        help="join a multi-process run described by the environment (JAXUW_* or the cluster's, e.g. Slurm)",
    )

    c = sub.add_parser(
        "compare",
        help="GA gains (the paper's or your run's) vs paper-manual vs PD on one scenario, with the paper's figures",
        description="Simulate GA gains (the paper's, labelled paper-GA, or a run's --gains-file, labelled "
        "'tuned (this run)'), paper-manual and PD gains on one "
        "scenario and write comparison.json, comparison.md and the paper's figures "
        "(Figs. 5, 6, 7–8, 9–10, 11, 12, 14, 15–16) as PNG and PDF.",
    )
    _add_config_args(c)
    c.add_argument(
        "--gains-file",
        metavar="RUN/best.json",
        action="append",
        default=[],
        help="your tuned gains, from a tune run, labelled 'tuned (this run)' (default: the paper's GA "
        "gains, paper-GA); with --scenarios, repeat it to compare several runs, each labelled by its folder",
    )
    c.add_argument(
        "--scenarios",
        metavar="FILE.toml",
        help="fitness distribution over a (held-out) scenario set instead of one scenario",
    )
    c.add_argument(
        "--out",
        metavar="DIR",
        help="output folder, new or empty (default: a fresh runs/compare-YYYYmmdd-HHMMSS)",
    )
    c.add_argument(
        "--force", action="store_true", help="write into a non-empty --out (same-named files are replaced)"
    )

    ck = sub.add_parser(
        "check",
        help="verify a run directory without running anything",
        description="Verify a tune run directory: each kept file against the manifest's "
        "SHA-256, the checkpoints read in full, and what --resume would do. Exit "
        "0 when every file verifies, 2 otherwise.",
    )
    ck.add_argument("run_dir", metavar="RUN_DIR")

    ca = sub.add_parser(
        "cache",
        help="the compile cache: where it is and what it holds, or empty it",
        description="jaxuw cache info: the compile cache's folder, its entries and size and the "
        "size limit; jaxuw cache clear: delete every entry.",
    )
    ca.add_argument("action", choices=("info", "clear"))

    pl = sub.add_parser(
        "plot",
        help="redraw a tune run's figures without re-running the GA",
        description="Redraw a tune run's figures from its files: GA convergence (Fig. 6) and, "
        "simulating the run's best gains once, Figs. 7–8, 9–10 and 11 (PNG and PDF).",
    )
    pl.add_argument("run_dir", metavar="RUN_DIR")
    pl.add_argument("--out", metavar="DIR", help="figure folder (default RUN_DIR/figures)")
    return p


def config_data(args) -> dict:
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


def flagged(msg: str, used: list[str]) -> str:
    field = msg.split(":", 1)[0]
    flag = FLAG_FIELDS.get(field)
    if flag and any(a == flag or a.startswith(flag + "=") for a in used):
        return f"{flag} ({field}):{msg.split(':', 1)[1]}"
    return msg


def prepare_out(path: str, what: str = "--out", force: bool | None = None) -> None:
    """Create ``path`` and check that it can be written, before any work is done. With ``force``
    False, a non-empty folder is refused (its files would mix with the new ones); None: no check."""
    import tempfile

    from jaxuw.run.io import make_dirs

    if force is False and os.path.isdir(path) and os.listdir(path):
        raise ConfigError(
            f"{what}: {path!r} is not empty (an earlier run's files would stay beside the new ones); "
            "choose a new folder or add --force"
        )
    try:
        make_dirs(path)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise ConfigError(f"{what}: cannot write to {path!r}: {exc.strerror or exc}") from None


# ------------------------------------------------------------------------------------ simulate
