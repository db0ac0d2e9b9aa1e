"""The run directory of ``jaxuw tune``: its checks, its lock, its timing file and its default name.

A run directory holds ``config.toml``, ``checkpoint.npz`` (the single source of truth) and the
previous ``checkpoint.prev.npz``, the files derived from it, ``manifest.json`` (their digests:
:mod:`jaxuw.run.manifest`), ``timing.json`` and, while a run is on, the lock ``.jaxuw.lock``. Everything
here runs on process 0 only and reports problems as one :class:`~jaxuw.config.ConfigError` line.
"""

from __future__ import annotations

import datetime
import json
import os
from typing import Any

import numpy as np

from jaxuw.config import Config, ConfigError, from_dict, to_dict
from jaxuw.config.settings import GASettings
from jaxuw.config.text import config_diff, dumps_toml, load_toml
from jaxuw.run.io import LockedError, RunLock, atomic_write_json, atomic_write_text, make_dirs
from jaxuw.run.manifest import MANIFEST, PREVIOUS, inspect, verify_for_resume, write_manifest

CHECKPOINT = "checkpoint.npz"
LOCK = ".jaxuw.lock"
#: what a run directory may hold when ``--resume`` restarts it from generation 0 (no checkpoint yet):
#: what :func:`open_run_dir` writes before the first iteration, as a run stopped while compiling leaves it
RESTARTABLE = {"config.toml", "scenarios.toml", MANIFEST, LOCK}


class RunWriteError(ConfigError):
    """A run directory could not be written (disk full, permissions): one line naming the file, what
    the checkpoint still holds and how to continue; ``path`` and ``strerror`` name the failed write."""

    def __init__(self, message: str, path: str | None = None, strerror: str | None = None):
        super().__init__(message)
        self.path, self.strerror = path, strerror


def _checkpoint_text(ck: str, name: str, default: str | None = None) -> str:
    """One text field of a checkpoint (``default`` if absent; required if ``None``); a damaged file
    is one ConfigError line."""
    try:
        with np.load(ck) as z:
            return str(z[name]) if name in z.files or default is None else default
    except Exception as exc:
        raise ConfigError(f"--resume: cannot read {ck!r} ({type(exc).__name__}: {exc})") from None


def saved_scenarios(ck: str) -> str:
    """The scenario fingerprint a checkpoint was written with ("" for the nominal scenario)."""
    return _checkpoint_text(ck, "scenarios", "")


def saved_method(ck: str) -> str:
    """The tuner a checkpoint was written by (``"ga"`` for a checkpoint without a ``method`` entry: jaxuw 0.1's)."""
    return _checkpoint_text(ck, "method", "ga")


def _saved_checkpoint_config(ck: str) -> dict[str, Any]:
    text = _checkpoint_text(ck, "config")  # a damaged file: its own one-line error
    try:
        return json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"--resume: cannot read {ck!r} (ValueError: {exc})") from None


def lock_run_dir(out: str) -> RunLock:
    try:
        return RunLock(os.path.join(out, LOCK)).acquire()
    except LockedError as exc:
        raise ConfigError(f"--resume: {out!r} is {exc}; wait for it to finish or stop it") from None


def clean_stale_temporaries(out: str) -> None:
    """Remove temp files a killed run left behind (an atomic write interrupted before its rename)."""
    for name in os.listdir(out):
        if name.startswith(".") and name.endswith(".tmp"):
            os.unlink(os.path.join(out, name))


def check_scenarios(ck: str | None, scenarios) -> None:
    """A resumed run (checkpoint ``ck``) must use the scenario set it was written with."""
    if not ck:
        return
    saved = saved_scenarios(ck)
    if saved != (scenarios.fingerprint() if scenarios else ""):
        raise ConfigError(
            "--scenarios: the scenario set (or --aggregate) differs from the run's "
            f"({'none' if not saved else json.loads(saved)['aggregate'] + ' over its set'})"
        )


def claim_run_dir(
    out: str, resume: bool, cfg: Config, scenarios=None, log=None
) -> tuple[RunLock | None, str | None]:
    """What one run does before it writes into ``out`` (a single run's directory, or one seed's of
    ``--seeds``): on a resume, take the lock first (nothing else may write while the files are
    verified) and verify the files (a newest checkpoint that fails gives way to the previous one, said
    through ``log``); then check the directory against ``resume``, ``cfg`` and ``scenarios``. Returns
    the lock (``None`` where none was taken; :func:`open_run_dir` takes it over) and the checkpoint to
    load (``None``: the run starts fresh)."""
    lock = lock_run_dir(out) if resume and os.path.isdir(out) else None
    try:
        if lock is not None:
            verify_for_resume(out, log=log)
        ck = check_run_dir(out, resume, cfg)
        check_scenarios(ck, scenarios)
    except BaseException:
        if lock is not None:
            lock.release()
        raise
    return lock, ck


def open_run_dir(out: str, cfg: Config, scenarios=None, lock: RunLock | None = None) -> RunLock:
    """Create ``out`` and take its lock (held until released; a second run on it exits 2; ``lock``: the
    one already taken), remove a killed run's temporaries, and write ``config.toml`` (and
    ``scenarios.toml``) if absent, with the manifest that vouches for them."""
    make_dirs(out)
    lock = lock or lock_run_dir(out)
    try:
        clean_stale_temporaries(out)
        wrote = False
        path = os.path.join(out, "config.toml")
        if not os.path.exists(path) or _saved_budget(path) != cfg.ga.generations:  # new, or a new budget
            atomic_write_text(path, dumps_toml(to_dict(cfg)))
            wrote = True
        if scenarios is not None and not os.path.exists(os.path.join(out, "scenarios.toml")):
            atomic_write_text(os.path.join(out, "scenarios.toml"), scenarios.to_toml())
            wrote = True
        if wrote:
            write_manifest(out)
    except BaseException:
        lock.release()
        raise
    return lock


def _saved_budget(path: str) -> int | None:
    """``ga.generations`` of a run's ``config.toml`` (the default where it names none)."""
    ga = load_toml(path, "--resume").get("ga", {})
    return ga.get("generations", GASettings().generations) if isinstance(ga, dict) else None


def run_budget(out: str) -> int | None:
    """The iteration budget (``ga.generations``) of the run in ``out``; ``None`` where its
    ``config.toml`` cannot be read (verification names that)."""
    try:
        return _saved_budget(os.path.join(out, "config.toml"))
    except ConfigError:
        return None


def is_run_dir(out: str) -> bool:
    """Whether ``out`` holds a jaxuw run: a ``config.toml`` or a checkpoint."""
    return any(os.path.exists(os.path.join(out, n)) for n in ("config.toml", CHECKPOINT, PREVIOUS))


def check_run_dir(out: str, resume: bool, cfg: Config) -> str | None:
    """Validate the run directory against ``resume``; returns the checkpoint path to load, if any."""
    ck = os.path.join(out, CHECKPOINT)
    if not resume:
        if os.path.exists(out) and not os.path.isdir(out):
            raise ConfigError(f"--out: {out!r} exists and is not a directory")
        if os.path.isdir(out) and os.listdir(out):
            raise ConfigError(f"--out: {out!r} is not empty (use --resume to continue a run there)")
        return None
    verdict = check_resumable(out)
    if verdict.checkpoint:
        ck = os.path.join(out, verdict.checkpoint)  # the previous one where the newest fails (kept, resumed)
    if os.path.exists(ck):
        saved = _saved_checkpoint_config(ck)
    else:
        saved = load_toml(os.path.join(out, "config.toml"), "--resume")
    if isinstance(saved.get("sim"), dict) and "policy" not in saved["sim"]:
        # written before the step-size policy existed: that run integrated on the uniform grid, so a
        # resume must say --set sim.policy=uniform rather than silently switch the integration
        saved["sim"]["policy"] = "uniform"
    if (
        isinstance(saved.get("sim"), dict)
        and "window_dt" not in saved["sim"]
        and saved["sim"]["policy"] == "multirate"
    ):
        # written before sim.window_dt existed: its multirate fine part was sim.integrator at sim.dt
        saved["sim"]["window_dt"] = saved["sim"].get("dt", 1e-4)
        saved["sim"]["window_integrator"] = saved["sim"].get("integrator", "rk4")
    try:  # fields added since the run was written take their defaults
        saved = to_dict(from_dict(saved))
    except ConfigError:
        pass
    ga = saved.get("ga")
    if isinstance(ga, dict) and ga.get("generations") != cfg.ga.generations:
        # the budget may change on resume, down to the iterations already done: the GA's (and every
        # tuner's) next iteration depends on its state only, so the run equals an uninterrupted one
        if cfg.ga.generations < verdict.iterations:
            raise ConfigError(
                f"ga.generations: the run in {out!r} has done {verdict.iterations}; a resume sets a budget "
                f">= {verdict.iterations} (got {cfg.ga.generations})"
            )
        ga["generations"] = cfg.ga.generations
    diff = config_diff(saved, to_dict(cfg))
    if diff:
        raise ConfigError(f"--resume: the configuration differs from the run's: {'; '.join(diff)}")
    return ck if os.path.exists(ck) else None


def check_resumable(out: str, what: str = "--resume"):
    """The verdict (:func:`jaxuw.run.manifest.inspect`) on ``out`` as a run that ``--resume`` can
    continue; one ConfigError line where it cannot: no such folder, not a jaxuw run, a failed
    verification, or results without a checkpoint (a resume would restart over them). ``jaxuw check``
    and ``jaxuw tune --resume`` ask the same question here."""
    if not os.path.isdir(out):
        raise ConfigError(f"{what}: no run directory {out!r}")
    verdict = inspect(out)  # read-only; a run directory that fails verification is one line, here
    if not is_run_dir(out):
        raise ConfigError(f"{what}: {out!r} holds no jaxuw run (no config.toml or {CHECKPOINT})")
    if verdict.checkpoint is None:
        others = sorted(set(os.listdir(out)) - RESTARTABLE)
        if others:
            raise ConfigError(
                f"{what}: {out!r} has no {CHECKPOINT} but holds {', '.join(others)}: resuming would "
                "restart the run and overwrite them (move them away, or tune into a new --out)"
            )
    return verdict


def write_timing(out: str, timing: dict[str, Any]) -> None:
    """``timing.json``: this call's timings at the top level, those of the earlier calls of a resumed
    run kept under ``earlier_calls``."""
    path = os.path.join(out, "timing.json")
    previous = []
    if os.path.exists(path):
        try:
            with open(path) as fh:
                old = json.load(fh)
            previous = old.pop("earlier_calls", []) + [old]
        except (OSError, ValueError):
            previous = []
    try:
        atomic_write_json(path, {**timing, "earlier_calls": previous})
    except OSError as exc:
        raise RunWriteError(
            f"cannot write {path} ({exc.strerror or exc}); the checkpoint and results in {out} are "
            "complete, only this call's timings are lost"
        ) from None


def default_run_dir(root: str = "runs", prefix: str = "tune") -> str:
    """A fresh ``runs/<prefix>-YYYYmmdd-HHMMSS`` (suffixed -2, -3, … if taken)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path, k = os.path.join(root, f"{prefix}-{stamp}"), 1
    while os.path.exists(path):
        k += 1
        path = os.path.join(root, f"{prefix}-{stamp}-{k}")
    return path
