"""A tuning run's record, its checkpoint and the files derived from it, for every strategy.

:class:`Run` holds the strategy's state and, per iteration, the candidates, their metrics, how many
were simulated (the rest came from the cache) and the wall time. The checkpoint
(``checkpoint.npz``, :meth:`Run.save`) is the single source of truth: ``history.csv``,
``best.json`` and ``population.npz`` are rewritten from it (:func:`write_outputs`), so a run
killed at any moment (even between two files) and resumed ends with the same files as an
uninterrupted one.
"""

from __future__ import annotations

import csv
import io
import json
import os
from typing import Any

import numpy as np

from jaxuw.config import Config, ConfigError, to_dict
from jaxuw.config.params import Gains
from jaxuw.config.rules import loop_settings
from jaxuw.opt.state import state_arrays, state_from_arrays
from jaxuw.run.io import atomic_savez, atomic_write_json, atomic_write_text
from jaxuw.run.manifest import MANIFEST, rotate_checkpoint, write_manifest
from jaxuw.run.rundir import CHECKPOINT, RunWriteError
from jaxuw.sim.simulate import metrics_dict


class Run:
    """The complete state of a run: ``state`` (the strategy's) and the per-iteration record."""

    def __init__(self, strategy, cfg: Config, scenarios=None, state=None):
        self.strategy, self.cfg, self.scenarios = strategy, cfg, scenarios
        self.state = strategy.init(cfg.ga.seed) if state is None else state
        self.candidates: list[np.ndarray] = []
        self.metrics: list[dict[str, np.ndarray]] = []
        self.n_evaluated: list[int] = []
        self.wall: list[float] = []
        self.cache: dict[bytes, dict[str, Any]] = {}

    def __len__(self) -> int:
        return len(self.candidates)

    def add(self, candidates, metrics, n_eval: int, wall: float, state) -> None:
        self.candidates.append(np.asarray(candidates))
        self.metrics.append(metrics)
        self.n_evaluated.append(int(n_eval))
        self.wall.append(float(wall))
        self.state = state
        for i, c in enumerate(self.candidates[-1]):
            self.cache.setdefault(c.tobytes(), {k: v[i] for k, v in metrics.items()})

    # --- the cache: simulate only candidates never evaluated before
    def pending(self, candidates) -> list[np.ndarray]:
        """The candidates not in the cache, each unique one once, in order."""
        out, seen = [], set()
        for c in candidates:
            key = c.tobytes()
            if key not in self.cache and key not in seen:
                seen.add(key)
                out.append(c)
        return out

    def assemble(self, candidates, pending, fresh: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The iteration's metrics: ``fresh`` (rows of ``pending``) for new candidates, the cache for the rest."""
        new = {c.tobytes(): {k: v[j] for k, v in fresh.items()} for j, c in enumerate(pending)}
        rows = [self.cache.get(c.tobytes()) or new[c.tobytes()] for c in candidates]
        return {k: np.stack([r[k] for r in rows]) for k in rows[0]}

    # --- derived quantities
    def best(self):
        """(iteration, index) of the first candidate with the lowest fitness so far."""
        where = (0, int(np.argmin(self.metrics[0]["fitness"])))
        for g, m in enumerate(self.metrics):
            i = int(np.argmin(m["fitness"]))
            if m["fitness"][i] < self.metrics[where[0]]["fitness"][where[1]]:
                where = (g, i)
        return where

    def history(self) -> list[dict[str, Any]]:
        """One row per iteration with every column any strategy writes (``history_columns`` picks)."""
        rows, best, sims = [], np.inf, 0
        for g, m in enumerate(self.metrics):
            fit = m["fitness"]
            ok = np.isfinite(fit)
            bad = ~ok
            if "grad" in m:  # the gradient method: a non-finite gradient counts as diverged too
                bad = bad | ~np.all(np.isfinite(m["grad"]), axis=1) | ~np.isfinite(m["loss"])
            best = min(best, float(fit.min()))
            sims += self.n_evaluated[g]
            rows.append(
                dict(
                    generation=g,
                    iteration=g,
                    simulations=sims,
                    best=best,
                    iteration_best=float(fit.min()),
                    mean=float(fit[ok].mean()) if ok.any() else float("inf"),
                    worst=float(fit[ok].max()) if ok.any() else float("inf"),
                    n_diverged=int(bad.sum()),
                    n_evaluated=self.n_evaluated[g],
                    wall_s=self.wall[g],
                )
            )
        return rows

    def best_record(self) -> dict[str, Any]:
        """``best.json``: the method, the best gains, their fitness and metrics, where they were found."""
        g, i = self.best()
        cand = self.candidates[g][i]
        m = {k: v[i] for k, v in self.metrics[g].items()}
        rec = {
            "method": self.strategy.name,
            "gains": Gains.as_dict(self.strategy.gains(cand)),
            "fitness": float(m["fitness"]),
            **self.strategy.best_fields(cand),
            self.strategy.iteration_column: g,
            "simulations": int(sum(self.n_evaluated)),
            "metrics": metrics_dict(m),
            "loop": loop_settings(self.cfg),
        }
        if self.scenarios:
            sc = self.scenarios
            rec["scenarios"] = {
                "count": sc.size,
                "aggregate": sc.aggregate,
                "names": list(sc.names),
                "fitness": [float(v) for v in m["scenario_fitness"]],
                "diverged": [bool(v) for v in m["scenario_diverged"]],
            }
        return rec

    # --- checkpoint
    def save(self, path) -> None:
        keys = self.metrics[0].keys()
        atomic_savez(
            path,
            method=np.asarray(self.strategy.name),
            populations=np.stack(self.candidates),
            n_evaluated=np.asarray(self.n_evaluated),
            wall_s=np.asarray(self.wall),
            config=np.asarray(json.dumps(to_dict(self.cfg))),
            scenarios=np.asarray(self.scenarios.fingerprint() if self.scenarios else ""),
            **state_arrays(self.state),
            **{f"metric_{k}": np.stack([m[k] for m in self.metrics]) for k in keys},
        )

    @classmethod
    def load(cls, path, strategy, cfg: Config, scenarios=None) -> Run:
        run = cls(strategy, cfg, scenarios)
        with np.load(path) as z:
            method = str(z["method"]) if "method" in z.files else "ga"
            if method != strategy.name:
                raise ConfigError(
                    f"--method: the run was tuned with {method}, not {strategy.name} "
                    f"(resume it with --method {method})"
                )
            keys = [k[7:] for k in z.files if k.startswith("metric_")]
            for g in range(len(z["populations"])):
                run.add(
                    z["populations"][g],
                    {k: z[f"metric_{k}"][g] for k in keys},
                    int(z["n_evaluated"][g]),
                    float(z["wall_s"][g]),
                    run.state,
                )
            if "state_0" in z.files:
                run.state = state_from_arrays(strategy.init(cfg.ga.seed), z)
            elif "rng_state" in z.files and hasattr(strategy, "state_of_old_checkpoint"):
                run.state = strategy.state_of_old_checkpoint(z, run)  # jaxuw 0.1: the generator as JSON
            else:
                raise KeyError("state_0")
        return run


def load_checkpoint(ck: str, strategy, cfg: Config, scenarios=None) -> Run:
    try:
        return Run.load(ck, strategy, cfg, scenarios)
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"--resume: cannot read {ck!r} ({type(exc).__name__}: {exc})") from None


def history_csv(rows, columns) -> str:
    """Rows (dicts) as CSV text; floats by ``repr`` so that they read back exactly."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([repr(r[c]) if isinstance(r[c], float) else r[c] for c in columns])
    return buf.getvalue()


def write_outputs(run: Run, out: str) -> None:
    """The derived files, each atomic, rewritten from the run's record."""
    s = run.strategy
    atomic_write_text(os.path.join(out, "history.csv"), history_csv(run.history(), s.history_columns))
    atomic_write_json(os.path.join(out, "best.json"), run.best_record())
    keys = run.metrics[0].keys()
    cands = np.stack(run.candidates)
    extra = {"chromosomes": cands} if s.name == "ga" else {}
    atomic_savez(
        os.path.join(out, "population.npz"),
        **extra,
        genes=s.genes(cands),
        **{k: np.stack([m[k] for m in run.metrics]) for k in keys},
    )


def save_iteration(run: Run, out: str, iterations: int, resume_dir: str | None = None) -> None:
    """Checkpoint first (atomic, the current one kept as ``checkpoint.prev.npz``), then the derived files,
    then the manifest of their digests (:mod:`jaxuw.run.manifest`); an OSError becomes one RunWriteError line
    (naming ``jaxuw tune --resume resume_dir``, default ``out``)."""
    ck = os.path.join(out, CHECKPOINT)
    rotate_checkpoint(out)  # the current one is kept as checkpoint.prev.npz too
    for path, write, kept in (
        (ck, lambda: run.save(ck), len(run) - 1),
        (out, lambda: write_outputs(run, out), len(run)),
        (os.path.join(out, MANIFEST), lambda: write_manifest(out), len(run)),
    ):
        try:
            write()
        except OSError as exc:
            where = getattr(exc, "filename", None) or path
            raise RunWriteError(
                f"cannot write {where} ({exc.strerror or exc}); {ck} holds {kept} of {iterations} "
                f"{run.strategy.iteration_column}s: free space, then continue with: jaxuw tune --resume {resume_dir or out}",
                path=where,
                strerror=exc.strerror or str(exc),
            ) from None
