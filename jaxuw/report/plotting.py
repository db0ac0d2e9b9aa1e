"""Figures of the paper (docs/MODEL.md §6) from jaxuw traces and tune histories.

Figures are ``matplotlib.figure.Figure`` objects drawn on their own Agg canvas, not pyplot figures:
importing this module never changes matplotlib's backend (a notebook keeps its own), and nothing is
shown or left open.

Every function takes plain data (trace dicts as returned by ``simulate(trace=True).trace``, history
rows) and writes ``<stem>.png`` and ``<stem>.pdf`` into a folder, closing its figure. The simulator
core never imports this module.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence

import matplotlib
import matplotlib.ticker
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jaxuw.run.io import atomic_write_bytes, make_dirs

#: Colours by controller; any other name (the GA gains: ``paper-GA`` or ``tuned (this run)``) is C0.
COLOURS = {"paper-manual": "C1", "PD": "C3", "desired": "k"}


def _subplots(*args, figsize=None, **kw):
    """``plt.subplots`` without pyplot: a Figure on an Agg canvas (constrained layout, so a legend
    can sit outside the axes) and its axes."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(*args, **kw)


def _legend_outside(fig, ax, side="above"):
    """One legend for the whole figure from ``ax``'s lines, outside the axes so that it covers no
    curve: above them in one row, or to their right in one column."""
    handles, labels = ax.get_legend_handles_labels()
    if side == "above":
        fig.legend(handles, labels, loc="outside upper center", ncol=len(labels), fontsize=8, frameon=False)
    else:
        fig.legend(handles, labels, loc="outside right upper", fontsize=8, frameon=False)


def _grid(ax):
    """Major grid lines, and fainter minor ones (a log axis spanning a few decades has many)."""
    ax.grid(alpha=0.3)
    ax.grid(alpha=0.1, which="minor")


#: the resolution of the PNG files (dots per inch) and the margin around a figure's artists (inches)
DPI, PAD_INCHES = 130, 0.1


def _save(fig, folder: str, stem: str) -> list[str]:
    """``stem.png`` and ``stem.pdf`` in ``folder``, each written atomically, cropped to the figure's
    artists plus :data:`PAD_INCHES` (``bbox_inches="tight"``).

    The layout is made once, on the PNG's renderer, and both files are drawn from it: matplotlib
    would otherwise run the constrained layout and the tight-box measurement again for each file,
    two draws per file, which was most of a figure's time."""
    make_dirs(folder)
    fig.dpi = DPI
    fig.draw_without_rendering()  # the constrained layout, once
    with matplotlib.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)  # keep the positions it found (and no draw to redo it) for both files
    bbox = fig.get_tightbbox().padded(PAD_INCHES)
    paths = []
    for ext in ("png", "pdf"):
        p = os.path.join(folder, f"{stem}.{ext}")
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, dpi=DPI, bbox_inches=bbox)
        atomic_write_bytes(p, buf.getvalue())
        paths.append(p)
    return paths


def _clip_startup(ax, t, ys, t0=1.0):
    """Fit the y-range to t ≥ t0 so the start-up spike (φ̇(0) = 0 ≠ φ̇_d(0)) does not flatten the rest
    (a figure's caption says so, not its title)."""
    keep = np.asarray(t) >= t0
    if keep.sum() < 2:
        return
    lo = min(float(np.min(y[keep])) for y in ys)
    hi = max(float(np.max(y[keep])) for y in ys)
    pad = 0.08 * (hi - lo or 1.0)
    ax.set_ylim(lo - pad, hi + pad)


def log_floor(ys, q: float = 1.0) -> float | None:
    """The lower limit of a log-scale panel of |y| curves: the smallest of the curves' ``q``-th
    percentiles of their positive values. An exact zero (e1(0) = 0) or a zero crossing would
    otherwise pull the axis down to round-off (1e-16) and squash the signal into its top decades;
    every curve keeps at least 99 % of its samples above the floor. None without positive data."""
    floors = []
    for y in ys:
        a = np.abs(np.asarray(y, np.float64)).ravel()
        a = a[np.isfinite(a) & (a > 0)]
        if a.size:
            floors.append(float(np.percentile(a, q)))
    return min(floors) if floors else None


def _abs_log(ax, curves):
    """``curves`` = [(t, y, plot keywords), …]: |y| of each on a log scale, the axis starting at
    :func:`log_floor` (samples below it drawn at the floor)."""
    floor = log_floor([y for _, y, _ in curves])
    for t, y, kw in curves:
        a = np.abs(np.asarray(y, np.float64))
        ax.semilogy(t, a if floor is None else np.maximum(a, floor), **kw)
    if floor is not None:
        ax.set_ylim(bottom=floor)


def water_current(trace: dict[str, np.ndarray], folder: str) -> list[str]:
    """Fig. 5: the water current speed."""
    fig, ax = _subplots(figsize=(6, 3))
    ax.plot(trace["t"], np.hypot(trace["v_w"][:, 0], trace["v_w"][:, 1]))
    ax.set(xlabel="t (s)", ylabel="|v_w| (m/s)", title="Water current (Fig. 5)")
    ax.grid(alpha=0.3)
    return _save(fig, folder, "fig05_current")


def convergence(history: Sequence[dict], folder: str) -> list[str]:
    """Fig. 6: best (so far) fitness per generation, and below it on its own axis the mean, log scales. A history of another
    tuner (``jaxuw tune --method``: iteration, best, iteration_best) is drawn the same way."""
    ga = "generation" in history[0]
    g = [int(r["generation" if ga else "iteration"]) for r in history]
    best = [float(r["best"]) for r in history]
    second = [float(r["mean" if ga else "iteration_best"]) for r in history]
    # two panels: the mean's spikes (a near-diverged member) would squash the best-so-far curve
    fig, (ax, ax2) = _subplots(2, 1, figsize=(6, 5), sharex=True, height_ratios=(3, 2))
    ax.semilogy(g, best, "o-", ms=3, label="best so far")
    ax.set(ylabel="best fitness (eq. 40)", title="GA convergence (Fig. 6)" if ga else "Tuner convergence")
    ax2.semilogy(
        g,
        second,
        ".--",
        color="C1",
        alpha=0.8,
        label="mean (non-diverged)" if ga else "best of the iteration",
    )
    ax2.set(xlabel="generation" if ga else "iteration", ylabel="fitness")
    for a in (ax, ax2):
        a.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        a.grid(alpha=0.3, which="both")
        a.legend()
    return _save(fig, folder, "fig06_convergence")


def tracking(trace, folder: str, label: str | None = None, waypoints=None) -> list[str]:
    """Figs. 7–8: actual vs desired trajectory and |tracking error| per link (log scale) of the
    controller ``label``; with ``waypoints = (t, phi)`` the waypoints the desired spline passes
    through are marked. The legend sits above the panels, off the curves."""
    fig, axes = _subplots(2, 2, figsize=(10, 6), sharex=True)
    for j in range(2):
        axes[0, j].plot(trace["t"], trace["phi_d"][:, j], "k--", lw=1.2, label="desired φ_d")
        if waypoints is not None:
            axes[0, j].plot(
                np.asarray(waypoints[0]),
                np.asarray(waypoints[1])[:, j],
                "ks",
                ms=4,
                mfc="none",
                label="waypoints",
            )
        axes[0, j].plot(
            trace["t"],
            trace["phi"][:, j],
            COLOURS.get(label, "C0"),
            lw=0.9,
            label=f"actual φ, {label}" if label else "actual φ",
        )
        axes[0, j].set(ylabel=f"φ{j + 1} (rad)", title=f"Link {j + 1} (Fig. {7 + j})")
        _abs_log(
            axes[1, j], [(trace["t"], trace["e1"][:, j], {"lw": 0.8, "color": COLOURS.get(label, "C0")})]
        )
        axes[1, j].set(xlabel="t (s)", ylabel=f"|e1,{j + 1}| (rad)")
        for a in axes[:, j]:
            _grid(a)
    _legend_outside(fig, axes[0, 0])
    return _save(fig, folder, "fig07_08_tracking")


def disturbance(trace, folder: str) -> list[str]:
    """Figs. 9–10: external disturbance f_dis, its DO estimate (y-range fitted to t ≥ 1 s), and the DO
    error per link (log scale)."""
    fig, axes = _subplots(2, 2, figsize=(10, 6), sharex=True)
    for j in range(2):
        axes[0, j].plot(trace["t"], trace["f_dis"][:, j], "k", lw=1.0, label="f_dis (drag)")
        axes[0, j].plot(trace["t"], trace["fhat"][:, j], "C0--", lw=0.9, label="DO estimate f̂_T")
        axes[0, j].set(ylabel=f"torque {j + 1} (N·m)", title=f"Link {j + 1} (Fig. {9 + j})")
        _clip_startup(axes[0, j], trace["t"], [trace["f_dis"][:, j], trace["fhat"][:, j]])
        _abs_log(axes[1, j], [(trace["t"], trace["ftilde"][:, j], {"lw": 0.8, "color": "C2"})])
        axes[1, j].set(xlabel="t (s)", ylabel=f"DO error |f̃_T,{j + 1}| (N·m)")
        for a in axes[:, j]:
            _grid(a)
    _legend_outside(fig, axes[0, 0])
    return _save(fig, folder, "fig09_10_disturbance")


def torques(traces: dict[str, dict], folder: str, stem: str, title: str) -> list[str]:
    """Figs. 11 and 14: input torques per joint for one or several controllers (named in the legend
    beside the panels), the y-range fitted to t ≥ 1 s."""
    fig, axes = _subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for name, tr in traces.items():
        for j in range(2):
            axes[j].plot(tr["t"], tr["tau"][:, j], color=COLOURS.get(name, "C0"), lw=0.9, label=name)
    for j in range(2):
        axes[j].set(ylabel=f"τ{j + 1} (N·m)")
        _clip_startup(axes[j], next(iter(traces.values()))["t"], [tr["tau"][:, j] for tr in traces.values()])
        axes[j].grid(alpha=0.3)
    axes[0].set_title(title)
    _legend_outside(fig, axes[0], "right")
    axes[1].set_xlabel("t (s)")
    return _save(fig, folder, stem)


def error_comparison(traces: dict[str, dict], folder: str, stem: str, title: str) -> list[str]:
    """Figs. 12, 15–16: |tracking error| per link for several controllers, log scale."""
    fig, axes = _subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for j in range(2):
        _abs_log(
            axes[j],
            [
                (tr["t"], tr["e1"][:, j], {"color": COLOURS.get(k, "C0"), "lw": 0.8, "label": k})
                for k, tr in traces.items()
            ],
        )
        axes[j].set(ylabel=f"|e1,{j + 1}| (rad)")
        _grid(axes[j])
    axes[0].set_title(title)
    _legend_outside(fig, axes[0], "right")
    axes[1].set_xlabel("t (s)")
    return _save(fig, folder, stem)


def all_figures(traces: dict[str, dict], folder: str, history=None, waypoints=None) -> list[str]:
    """Every figure of docs/MODEL.md §6 from the traces of the proposed controller with GA gains (the
    first entry, by its label: ``paper-GA`` or ``tuned (this run)``), 'paper-manual' and 'PD'."""
    label, ga = next(iter(traces.items()))
    files = water_current(ga, folder)
    if history:
        files += convergence(history, folder)
    files += tracking(ga, folder, label=label, waypoints=waypoints)
    files += disturbance(ga, folder)
    files += torques({label: ga}, folder, "fig11_torques", "Input torques (Fig. 11)")
    if "paper-manual" in traces:
        pair = {label: ga, "paper-manual": traces["paper-manual"]}
        files += error_comparison(
            pair, folder, "fig12_errors_ga_vs_manual", "Tracking errors, GA vs manual gains (Fig. 12)"
        )
        files += torques(
            pair, folder, "fig14_torques_ga_vs_manual", "Input torques, GA vs manual gains (Fig. 14)"
        )
    if "PD" in traces:
        files += error_comparison(
            {"PD": traces["PD"], label: ga},
            folder,
            "fig15_16_pd_vs_proposed",
            "Tracking errors, PD vs the proposed controller (Figs. 15–16)",
        )
    return files


def scenario_distribution(
    fitness: dict[str, np.ndarray],
    diverged: dict[str, np.ndarray],
    folder: str,
    title: str = "Fitness over the held-out scenarios",
) -> list[str]:
    """Box plot (with the points) of log10 fitness per controller over a scenario set; diverged
    scenarios are left out of the box and counted in the label."""
    fig, ax = _subplots(figsize=(1.8 + 1.6 * len(fitness), 4.2))
    names = list(fitness)
    data = [np.log10(np.asarray(fitness[k])[~np.asarray(diverged[k])]) for k in names]
    ax.boxplot([d if len(d) else [np.nan] for d in data], whis=(0, 100), widths=0.5)
    for i, d in enumerate(data, start=1):
        ax.plot(np.full(len(d), i) + np.linspace(-0.12, 0.12, len(d)), d, ".", alpha=0.5, color="C0")
    ax.set_xticks(range(1, len(names) + 1), [f"{k}\n{int(np.sum(diverged[k]))} diverged" for k in names])
    ax.set_ylabel("log10 fitness (eq. 40)")
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    return _save(fig, folder, "scenarios_fitness")


def seeds_spread(
    curves: dict[int, Sequence[float]],
    gene_names: Sequence[str],
    positions: np.ndarray,
    folder: str,
    stem: str = "seeds",
) -> list[str]:
    """Many GA seeds (``jaxuw tune --seeds``): best fitness so far per seed (left) and where each
    seed's best gains lie in their search range, 0 = lowest level, 1 = highest (right; one dot per
    seed, the median as a bar)."""
    fig, (a, b) = _subplots(1, 2, figsize=(10, 3.8), gridspec_kw={"width_ratios": [3, 2]})
    for s, c in curves.items():
        a.semilogy(np.arange(len(c)), np.where(np.isfinite(c), c, np.nan), lw=1, label=f"seed {s}")
    a.set(xlabel="generation", ylabel="best fitness so far (eq. 40)", title=f"{len(curves)} GA seeds")
    a.grid(alpha=0.3, which="both")
    if len(curves) <= 10:
        a.legend(fontsize=7, ncol=2)
    pos = np.asarray(positions, float)
    rng = np.random.default_rng(0)
    for j in range(len(gene_names)):
        x = j + 0.15 * (rng.random(len(pos)) - 0.5)
        b.plot(x, pos[:, j], "o", ms=4, alpha=0.7, color="C0")
        b.plot([j - 0.3, j + 0.3], [np.median(pos[:, j])] * 2, "k-", lw=2)
    greek = {"psi": "ψ", "mu": "μ"}
    labels = [greek.get(n, n.replace("gamma", "γ")) for n in gene_names]
    b.set_xticks(range(len(gene_names)), labels)
    b.set(ylim=(-0.03, 1.03), ylabel="position in the search range", title="best gains across seeds")
    b.grid(alpha=0.3, axis="y")
    paths = _save(fig, folder, stem)
    return paths
