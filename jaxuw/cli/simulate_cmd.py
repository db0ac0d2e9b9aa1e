"""``jaxuw simulate`` and the terminal formatting of results."""

from __future__ import annotations

import math
import os
import sys
import time

from jaxuw.cli.parser import config_data, prepare_out
from jaxuw.config import ConfigError, from_dict
from jaxuw.config.rules import describe_loop
from jaxuw.config.text import parse_assignments


def cmd_simulate(args) -> int:
    from jaxuw.config import parse_gains, parse_pd_gains
    from jaxuw.config.params import GAIN_PRESETS

    data = config_data(args)
    if args.controller:
        data.setdefault("controller", {})["kind"] = args.controller
    cfg = from_dict(data)
    if args.gains and cfg.controller.kind == "pd":
        raise ConfigError("--gains: sets the nn-do gains; the pd controller takes --pd-gains Kp=…,Kv=…")
    if args.gains:
        if args.gains in GAIN_PRESETS:
            cfg = cfg.replace(gains=GAIN_PRESETS[args.gains])
        elif "=" in args.gains:
            cfg = cfg.replace(
                gains=parse_gains(
                    parse_assignments(args.gains, "--gains"),
                    GAIN_PRESETS["paper-ga"],
                    what="--gains",
                    n_links=len(cfg.plant.m_dry),
                )
            )
        else:
            raise ConfigError(
                f"--gains: must be paper-ga, paper-manual or NAME=VALUE pairs (got {args.gains!r})"
            )
    if args.pd_gains:
        cfg = cfg.replace(pd_gains=parse_pd_gains(parse_assignments(args.pd_gains, "--pd-gains")))
    cfg = from_dict({}, base=cfg)  # validate the result once more
    if args.out:
        prepare_out(args.out, force=args.force)

    from jaxuw.run.io import atomic_savez, atomic_write_json
    from jaxuw.sim.simulate import simulate

    if cfg.controller.kind == "nn-do":
        from jaxuw.opt.ga import design_violations

        bad = design_violations(cfg.gains)
        if bad:  # a legitimate experiment: warn, keep running
            print(
                f"jaxuw simulate: warning: the gains violate the paper's design conditions (eq. 55): "
                f"{', '.join(bad)}",
                file=sys.stderr,
            )
    if args.conditioning and cfg.controller.kind != "nn-do":
        raise ConfigError(
            "--conditioning: measures the nn-do fitness; the pd controller has no gains to tune"
        )
    t0 = time.perf_counter()
    res = simulate(config=cfg, trace=bool(args.out))
    if args.conditioning:
        from jaxuw.sim.conditioning import fitness_spread
        from jaxuw.sim.simulate import stack_gains

        spread = fitness_spread(stack_gains([cfg.gains]), cfg)
        res.metrics["conditioning"] = {
            "delta_rad": spread["delta"],
            "spread": float(spread["spread"][0]),
            "grid": "uniform",
            "fitness": [float(v) for v in spread["fitness"][0]],
        }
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
        rows = [
            [c.strip().replace("\\|", "|") for c in _cells(r)]
            for r in block
            if not set(r.replace("|", "").strip()) <= set("-: ")
        ]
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


def _cells(row: str) -> list[str]:
    """Cells of a Markdown table row, splitting on pipes that are not escaped (``\\|``)."""
    inner = row.strip()[1:]
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith("\\|") else inner
    return [c.replace("\x00", "\\|") for c in inner.replace("\\|", "\x00").split("|")]


def format_summary(res, wall: float | None = None) -> str:
    m, cfg = res.metrics, res.config
    g = res.to_json()["gains"]
    grid = describe_loop(cfg)
    if m.get("stability_fallback"):
        grid += f" (diverged there: stability fallback to uniform {cfg.sim.integrator} at {cfg.sim.dt:g} s)"
    lines = [
        f"controller  {cfg.controller.kind}   gains  " + ", ".join(f"{k}={v:g}" for k, v in g.items()),
        f"scenario    {cfg.task.duration:g} s, {grid}, {cfg.sim.precision}, DO error: {cfg.controller.do_error}",
        f"{'':28s}" + "".join(f"{f'link {j + 1}':>12s}" for j in range(len(m["max_abs_e1_window"]))),
        f"{f'max|e1|, last {cfg.task.eval_window:g} s (rad)':28s}"
        + "".join(f"{v:12.4e}" for v in m["max_abs_e1_window"]),
        f"{f'max|f~_T|, last {cfg.task.eval_window:g} s (N m)':28s}"
        + "".join(f"{v:12.4e}" for v in m["max_abs_do_error_window"]),
    ]
    units = {
        "e1_iae": "rad s",
        "e1_ise": "rad^2 s",
        "e1_itae": "rad s^2",
        "tau_rms": "N m",
        "tau_variation": "N m/s",
    }
    terms = m.get("objectives", {})
    for name, unit in units.items():
        if name in terms:
            lines.append(f"{f'{name} ({unit})':28s}" + "".join(f"{v:12.4e}" for v in terms[name]))
    if "saturation" in terms:
        lines.append(
            f"{'at the limit (% of samples)':28s}" + "".join(f"{100 * v:12.1f}" for v in terms["saturation"])
        )
    objective = "terms: " + ", ".join(name for name, _ in cfg.task.terms) if cfg.task.terms else "eq. 40"
    lines.append(
        f"{f'fitness ({objective})':28s}{m['fitness']:12.6g}" + ("   DIVERGED" if m["diverged"] else "")
    )
    if "conditioning" in m:
        c = m["conditioning"]
        if not math.isfinite(c["spread"]):
            verdict = "a perturbed run diverged"
        else:
            verdict = (
                "well-conditioned"
                if c["spread"] <= 1e-6
                else (
                    "digits beyond the spread are noise"
                    if c["spread"] <= 1e-3
                    else "ILL-CONDITIONED: not converged at any step"
                )
            )
        lines.append(f"{'fitness spread, 1e-12 rad':28s}{c['spread']:12.2e}   ({verdict}; uniform grid)")
    if wall is not None:
        lines.append(f"{'wall time (s)':28s}{wall:12.2f}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ tune
