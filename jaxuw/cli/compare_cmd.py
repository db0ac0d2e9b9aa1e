"""``jaxuw compare`` and ``jaxuw plot``."""

from __future__ import annotations

import os

from jaxuw.cli.parser import config_data, prepare_out
from jaxuw.cli.simulate_cmd import plain_table
from jaxuw.config import ConfigError, from_dict


# ------------------------------------------------------------------------------------ compare, plot
def cmd_compare(args) -> int:
    from jaxuw.extras import require

    require("matplotlib", "jaxuw compare")  # the figures; before anything is written
    from jaxuw.report.compare import (
        compare,
        comparison_markdown,
        load_best_gains,
        load_run_config,
        read_history,
    )
    from jaxuw.run.rundir import default_run_dir
    from jaxuw.sim.simulate import make_config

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
            print(
                f"scenario from {os.path.join(run_dir, 'config.toml')} (any --config/--set/--duration/--dt "
                "given override it)"
            )
    cfg = from_dict(config_data(args), base=base)
    if args.scenarios:
        return _compare_scenarios(args, cfg)
    if gains is not None:
        make_config(gains, config=cfg)  # invalid gains are reported before anything is written
    out = args.out or default_run_dir(prefix="compare")
    prepare_out(out, force=args.force)
    res = compare(cfg, ga_gains=gains, out=out, history=history)
    print(plain_table(comparison_markdown(res["rows"], cfg)))
    print(f"wrote {len(res['files'])} files to {out}")
    return 0


def _compare_scenarios(args, cfg) -> int:
    """``jaxuw compare --scenarios``: paper-GA, paper-manual and every --gains-file over a scenario set."""
    from jaxuw.config.params import PAPER_GA, PAPER_MANUAL
    from jaxuw.report.compare import compare_scenarios, load_best_gains, scenarios_markdown
    from jaxuw.run.rundir import default_run_dir
    from jaxuw.sim import scenarios as S
    from jaxuw.sim.simulate import make_config

    sc = S.load(args.scenarios, cfg)
    # the paper's presets have one γ per link of the 2-link arm
    controllers = {"paper-GA": PAPER_GA, "paper-manual": PAPER_MANUAL} if len(cfg.plant.m_dry) == 2 else {}
    if not controllers and not args.gains_file:
        raise ConfigError(
            f"--gains-file: needed for a {len(cfg.plant.m_dry)}-link arm (the paper's gains are 2-link)"
        )
    for path in args.gains_file:
        label = os.path.basename(os.path.dirname(os.path.abspath(path))) or path
        while label in controllers:
            label += "'"
        controllers[label] = load_best_gains(path)
        make_config(controllers[label], config=cfg)
    out = args.out or default_run_dir(prefix="compare")
    prepare_out(out, force=args.force)
    res = compare_scenarios(cfg, sc, controllers, out=out)
    print(plain_table(scenarios_markdown(res["rows"], cfg, sc.size, os.path.basename(args.scenarios))))
    print(f"wrote {len(res['files'])} files to {out}")
    return 0


def cmd_plot(args) -> int:
    from jaxuw.extras import require

    require("matplotlib", "jaxuw plot")
    from jaxuw.report.compare import load_best_gains, load_run_config, plot_run

    if not os.path.isdir(args.run_dir):
        raise ConfigError(f"RUN_DIR: no such folder {args.run_dir!r}")
    if os.path.exists(os.path.join(args.run_dir, "seeds.json")) and not os.path.exists(
        os.path.join(args.run_dir, "best.json")
    ):
        raise ConfigError(
            f"RUN_DIR: {args.run_dir!r} is a multi-seed run (tune --seeds): plot one seed with "
            f"jaxuw plot {os.path.join(args.run_dir, 'seed-K')}; {os.path.join(args.run_dir, 'seeds.png')} shows every seed"
        )
    load_run_config(args.run_dir)  # clear errors before any work or output
    load_best_gains(os.path.join(args.run_dir, "best.json"), "RUN_DIR")
    out = args.out or os.path.join(args.run_dir, "figures")
    prepare_out(out)
    files = plot_run(args.run_dir, out)
    print(f"wrote {len(files)} files to {out}")
    return 0
