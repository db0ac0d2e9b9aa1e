"""High-level simulation API: validate on the host, cast to the chosen precision, run compiled.

``simulate`` runs one controller (``jaxuw.simulate``), with the stability fallback to the uniform
grid, and the helpers the batch evaluator (:mod:`jaxuw.sim.evaluator`, ``jaxuw.evaluate``) shares
with it: the precision context, the cast to arrays, the fallback. float64 is enabled only for
jaxuw's own computation (``jax.enable_x64`` as a context manager): importing or calling jaxuw never
flips the user's global JAX settings.
"""

from __future__ import annotations

import contextlib
import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxuw._version import __version__
from jaxuw.config import Config, ConfigError, to_dict, validate
from jaxuw.config.controller import Controller
from jaxuw.config.params import GAIN_PRESETS, Gains, PDGains, Plant, Task
from jaxuw.config.rules import loop_settings
from jaxuw.config.schema import static_fields
from jaxuw.config.sim import SimSettings
from jaxuw.sim.metrics import Metrics, Objectives
from jaxuw.sim.rollout import rollout_metrics_jit, rollout_trace_jit


def precision_context(sim: SimSettings):
    """``jax.enable_x64(True)`` for float64 (local to this computation), else a no-op."""
    return jax.enable_x64(True) if sim.precision == "float64" else contextlib.nullcontext()


def uniform_policy(cfg: Config) -> Config:
    """``cfg`` with ``sim.policy = "uniform"``: the reference grid, and the stability fallback of a
    multirate run that diverged (docs/guide/accuracy.md)."""
    return cfg.replace(sim=dataclasses.replace(cfg.sim, policy="uniform"))


def has_fallback(cfg: Config) -> bool:
    """Whether a diverged run is simulated again on the uniform grid: under the multirate policy of the
    continuous loop (the sampled loop has one grid, the control period's)."""
    return cfg.sim.policy == "multirate" and not cfg.controller.sampled


def uniform_fallback(cfg: Config, gains, result: dict[str, np.ndarray], bad, rerun) -> dict[str, np.ndarray]:
    """The stability fallback of a batch: under the multirate policy, the rows ``bad`` of ``result``
    (host arrays with a leading batch axis) are replaced by ``rerun(gains[bad], uniform_policy(cfg))``,
    so that only the uniform grid may call a run diverged. Returns ``result`` (updated in place)."""
    bad = np.array(bad, dtype=bool)  # a copy: ``bad`` may be result["diverged"] itself, which is overwritten
    if not has_fallback(cfg) or not bad.any():
        return result
    redo = rerun(jax.tree_util.tree_map(lambda a: np.asarray(a)[bad], gains), uniform_policy(cfg))
    for k in result:
        result[k][bad] = redo[k]
    return result


def dtype_of(sim: SimSettings):
    return jnp.float64 if sim.precision == "float64" else jnp.float32


def as_arrays(tree, dtype):
    """Convert every numeric field (tuples included) of a parameter dataclass/NamedTuple to arrays, the
    static fields of its schema aside."""
    if tree is None:
        return None
    if dataclasses.is_dataclass(tree):
        static = static_fields(type(tree))  # they stay as they are: jit's meta fields
        return dataclasses.replace(
            tree,
            **{
                f.name: as_arrays(getattr(tree, f.name), dtype)
                for f in dataclasses.fields(tree)
                if f.name not in static
            },
        )
    if isinstance(tree, tuple) and hasattr(tree, "_fields"):
        return type(tree)(*(as_arrays(v, dtype) for v in tree))
    return jnp.asarray(tree, dtype)


@dataclasses.dataclass
class SimResult:
    """Outcome of :func:`simulate`.

    metrics  ``max_abs_e1_window`` (rad, per link), ``max_abs_do_error_window`` (N·m, per link),
             ``fitness`` (eq. 40, ``inf`` when diverged), ``diverged``; the maxima are over the
             evaluation window (the last ``task.eval_window`` = 10 s by default); with ``trace=True``
             (and always for a sampled controller) also ``tau_peak`` and ``tau_rms`` (N·m per joint, over
             every step of the whole run) and, for a sampled controller, ``samples_at_limit`` (per joint,
             the samples whose command reached ±tau_max).
    trace    ``None``, or a dict of NumPy arrays with leading time axis: t, phi, phi_d, dphi, tau,
             f_dis, fhat, ftilde, e1, v_w.
    """

    metrics: dict[str, Any]
    config: Config
    trace: dict[str, np.ndarray] | None = None

    @property
    def fitness(self) -> float:
        return self.metrics["fitness"]

    @property
    def diverged(self) -> bool:
        return self.metrics["diverged"]

    def to_json(self) -> dict[str, Any]:
        """What ``metrics.json`` holds: the metrics, the gains by name, the full config, the version."""
        cfg = self.config
        gains = (
            cfg.gains.as_dict()
            if cfg.controller.kind == "nn-do"
            else {k: float(v) for k, v in cfg.pd_gains._asdict().items()}
        )
        return {
            **self.metrics,
            "controller": cfg.controller.kind,
            "gains": gains,
            "loop": loop_settings(cfg),
            "config": to_dict(cfg),
            "jaxuw_version": __version__,
        }


def metrics_dict(m) -> dict[str, Any]:
    """The JSON form of one rollout's metrics (a :class:`Metrics`, or a mapping with its field names)."""
    if isinstance(m, dict):
        objectives = Objectives(**{k: m[k] for k in Objectives._fields}) if "e1_iae" in m else None
        m = Metrics(**{k: m[k] for k in Metrics._fields if k != "objectives"}, objectives=objectives)
    out = {
        "max_abs_e1_window": [float(v) for v in np.asarray(m.max_abs_e1)],
        "max_abs_do_error_window": [float(v) for v in np.asarray(m.max_abs_ftilde)],
        "fitness": float(m.fitness),
        "diverged": bool(m.diverged),
    }
    if m.objectives is not None:  # every term of docs/MODEL.md §8, per joint
        out["objectives"] = {k: [float(v) for v in np.asarray(a)] for k, a in m.terms().items()}
    return out


def resolve_gains(gains) -> Gains | PDGains:
    if isinstance(gains, str):
        if gains not in GAIN_PRESETS:
            raise ConfigError(
                f"--gains: unknown preset {gains!r} (allowed: {', '.join(GAIN_PRESETS)} or K1=…,…)"
            )
        return GAIN_PRESETS[gains]
    if isinstance(gains, dict):
        return Gains.from_dict(gains)
    return gains


def make_config(
    gains=None,
    *,
    config: Config | None = None,
    plant: Plant | None = None,
    task: Task | None = None,
    controller: Controller | None = None,
    sim: SimSettings | None = None,
    pd_gains: PDGains | None = None,
) -> Config:
    """Merge keyword overrides into ``config`` (default: the paper's) and validate the result."""
    cfg = config or Config()
    kw = {
        k: v for k, v in dict(plant=plant, task=task, controller=controller, sim=sim).items() if v is not None
    }
    gains = resolve_gains(gains)
    if isinstance(gains, PDGains):
        kw["pd_gains"] = gains
        kw["controller"] = dataclasses.replace(kw.get("controller", cfg.controller), kind="pd")
    elif gains is not None:
        kw["gains"] = gains
    if pd_gains is not None:
        kw["pd_gains"] = pd_gains
    cfg = cfg.replace(**kw)
    validate(cfg)
    return cfg


def _trace_dict(tr) -> dict[str, np.ndarray]:
    out = {"t": np.asarray(tr.t), "phi": np.asarray(tr.phi), "dphi": np.asarray(tr.dphi)}
    out.update({k: np.asarray(v) for k, v in tr.signals._asdict().items()})
    return out


def _torque_dict(tr) -> dict[str, Any]:
    out = {
        "tau_peak": [float(v) for v in np.asarray(tr.tau_peak)],
        "tau_rms": [float(v) for v in np.asarray(tr.tau_rms)],
    }
    if tr.tau_at_limit is not None:
        out["samples_at_limit"] = [int(v) for v in np.asarray(tr.tau_at_limit)]
    return out


def simulate(
    gains=None,
    *,
    config: Config | None = None,
    plant: Plant | None = None,
    task: Task | None = None,
    controller: Controller | None = None,
    sim: SimSettings | None = None,
    pd_gains: PDGains | None = None,
    trace: bool = False,
) -> SimResult:
    """Simulate one closed loop and return its :class:`SimResult`.

    ``gains``: a :class:`Gains`, a preset name (``"paper-ga"``, ``"paper-manual"``), a dict by name,
    or a :class:`PDGains` (which selects the PD baseline). Unset arguments come from ``config``
    (default: the paper's scenario, :class:`jaxuw.Config`). ``trace=True`` also records the
    trajectory every ``sim.record_every·sim.dt`` seconds (10 ms).
    """
    cfg = make_config(
        gains, config=config, plant=plant, task=task, controller=controller, sim=sim, pd_gains=pd_gains
    )
    res = _simulate(cfg, trace)
    if has_fallback(cfg) and res.diverged:  # only the uniform grid may call a run diverged
        res = _simulate(uniform_policy(cfg), trace)
        res.config = cfg
        res.metrics["stability_fallback"] = True
    return res


def _simulate(cfg: Config, trace: bool) -> SimResult:
    ctrl, s = cfg.controller, cfg.sim
    with precision_context(s):
        dt = dtype_of(s)
        g = as_arrays(cfg.pd_gains if ctrl.kind == "pd" else cfg.gains, dt)
        args = (g, as_arrays(cfg.plant, dt), as_arrays(cfg.task, dt))
        if trace or ctrl.sampled:  # the sampled loop's torque statistics come with its trace, at no real cost
            tr, m = rollout_trace_jit(*args, ctrl=ctrl, sim=s.program_key(trace=True))
            if not trace:
                return SimResult({**metrics_dict(m), **_torque_dict(tr)}, cfg)
            return SimResult({**metrics_dict(m), **_torque_dict(tr)}, cfg, _trace_dict(tr))
        m = rollout_metrics_jit(*args, ctrl=ctrl, sim=s.program_key(), objectives=True)
        return SimResult(metrics_dict(m), cfg)


def stack_gains(gains_list) -> Gains:
    """A batch of :class:`Gains` (leading axis) from a list of single gain sets."""
    return Gains(*(np.stack([np.asarray(getattr(g, f), float) for g in gains_list]) for f in Gains._fields))
