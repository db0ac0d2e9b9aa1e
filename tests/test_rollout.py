"""Rollouts: RK4 order, vmap/jit equivalence, divergence as data, trace vs metrics, the NumPy twin."""

import functools

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np
import pytest

import jaxuw
from jaxuw.config.controller import Controller
from jaxuw.config.params import PAPER_GA, PAPER_MANUAL, Gains, Plant, Task
from jaxuw.config.sim import SimSettings
from jaxuw.sim.kernel import FusedStepper
from jaxuw.sim.loop import Body, initial_carry
from jaxuw.sim.rollout import (
    Integrate,
    rollout_metrics,
    rollout_metrics_jit,
    rollout_trace_jit,
    step_and_initial_state,
)
from jaxuw.sim.simulate import as_arrays, stack_gains
from tests import numpy_twin as twin
from tests.conftest import metrics_batch, random_gains

F64 = jnp.float64
PLANT = as_arrays(Plant(), F64)
SHORT = as_arrays(Task(duration=1.0, eval_window=0.5), F64)
CTRL = Controller()
FAST = SimSettings(
    policy="uniform", dt=5e-4
)  # short test horizons: the default 0.1 ms is for converged 60-s fitness


@functools.cache
def _final_state_program(integrator, duration=0.5):
    """x(duration) on the uniform grid of ``integrator`` as ONE compiled program for every step size: the
    rollout's own step (:class:`~jaxuw.sim.loop.Body` of the fused kernel, the time table carried
    from step to step) in a loop of n = duration / h steps, h and n traced arguments."""
    task = as_arrays(Task(duration=duration, eval_window=duration), F64)
    sim = SimSettings(policy="uniform", integrator=integrator)

    @jax.jit
    def run(gains, h, n):
        stepper, x0 = step_and_initial_state(gains, PLANT, task, CTRL, sim, integrator)
        assert isinstance(stepper, FusedStepper)
        clock = lambda k: (k.astype(h.dtype) * h, h, None)  # noqa: E731
        body = Body(Integrate(stepper, clock), clock, None, sim.max_speed)
        carry = body.start(initial_carry(gains, x0, sim.max_speed), jnp.int32(0))
        carry = jax.lax.fori_loop(0, n, lambda k, c: body(c, k)[0], carry)
        return jnp.concatenate([carry.x.phi, carry.x.dphi])

    return lambda gains, dt: np.asarray(
        run(as_arrays(gains, F64), jnp.asarray(dt, F64), jnp.int32(round(duration / dt)))
    )


def final_state(gains, dt, integrator="rk4"):
    return _final_state_program(integrator)(gains, dt)


# γ = 0: the leakage term γ|e2|Ŵ of eq. 14 is not differentiable where e2,j = 0 (and e2,2(0) = 0),
# which lowers RK4's observed order when γ ≠ 0; with γ = 0 the closed loop is smooth.
SMOOTH = Gains(K1=1.0, K2=5.0, psi=5.0, gamma=(0.0, 0.0), mu=40.0, B=5.0)


@pytest.mark.slow
def test_rk4_observed_order_is_four():
    """Observed order of RK4 on the smooth closed loop, in the asymptotic regime (dt ≤ 4 ms)."""
    ref = final_state(SMOOTH, 1.25e-4)
    errs = [np.abs(final_state(SMOOTH, dt) - ref).max() for dt in (4e-3, 2e-3, 1e-3)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.6) & (orders < 4.4)), (errs, orders)


@pytest.mark.slow
@pytest.mark.parametrize("integrator,top", [("dp5", 5.5), ("qsrk5", 5.6)])
def test_fifth_order_tableaux_observed_order_is_five(integrator, top):
    """The Dormand–Prince tableau (``"dp5"``) and the quasi-static one (``"qsrk5"``, the multirate
    window step) on the fused kernel: order 5 (the generic step equals the kernel's to 1e-12 per step,
    tests/test_kernel.py)."""
    ref = final_state(SMOOTH, 1.25e-4, integrator=integrator)
    errs = [np.abs(final_state(SMOOTH, dt, integrator=integrator) - ref).max() for dt in (4e-3, 2e-3, 1e-3)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 4.5) & (orders < top)), (errs, orders)


@pytest.mark.slow
def test_srk4_observed_order_is_four():
    """The extended-stability tableau (``"srk4"``, the multirate coarse step) on the fused kernel: order 4."""
    ref = final_state(SMOOTH, 1.25e-4, integrator="srk4")
    errs = [np.abs(final_state(SMOOTH, dt, integrator="srk4") - ref).max() for dt in (4e-3, 2e-3, 1e-3)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.6) & (orders < 4.6)), (errs, orders)


@pytest.mark.slow
def test_vmap_equals_single_and_jit_equals_eager(rng):
    sim = FAST
    batch = random_gains(rng, 4)
    out = metrics_batch(batch, PLANT, SHORT, ctrl=CTRL, sim=sim)
    for i in range(4):
        gi = jax.tree_util.tree_map(lambda a: jnp.asarray(a[i]), batch)
        single = rollout_metrics_jit(gi, PLANT, SHORT, ctrl=CTRL, sim=sim)
        for a, b in zip(jax.tree_util.tree_leaves(out), jax.tree_util.tree_leaves(single)):
            # Not bitwise: XLA fuses the batched and the single program differently, and the stiff
            # high-gain loop amplifies last-bit differences to ~1e-11 rad (on a 3-rad signal).
            np.testing.assert_allclose(np.asarray(a)[i], np.asarray(b), rtol=1e-6)
    gi = jax.tree_util.tree_map(lambda a: jnp.asarray(a[0]), batch)
    tiny = as_arrays(Task(duration=0.01, eval_window=0.01), F64)  # eager is op by op: 20 steps
    with jax.disable_jit():
        eager = rollout_metrics(gi, PLANT, tiny, CTRL, sim)
    jitted = rollout_metrics_jit(gi, PLANT, tiny, ctrl=CTRL, sim=sim)
    for a, b in zip(jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12)


@pytest.mark.slow
def test_diverging_member_is_flagged_and_isolated():
    blow = Gains(K1=511.0, K2=5e5, psi=511.0, gamma=(0.99, 0.99), mu=511.0, B=5e5)
    batch = stack_gains([PAPER_GA, blow, PAPER_MANUAL])
    out = metrics_batch(as_arrays(batch, F64), PLANT, SHORT, ctrl=CTRL, sim=FAST)
    assert [bool(d) for d in out.diverged] == [False, True, False]
    assert np.isinf(out.fitness[1]) and np.isfinite(np.asarray(out.fitness)[[0, 2]]).all()
    for i, g in ((0, PAPER_GA), (2, PAPER_MANUAL)):
        alone = rollout_metrics_jit(as_arrays(g, F64), PLANT, SHORT, ctrl=CTRL, sim=FAST)
        np.testing.assert_allclose(out.fitness[i], alone.fitness, rtol=1e-8)


@pytest.mark.slow
def test_trace_metrics_equal_metrics_mode():
    sim = SimSettings(
        policy="uniform", dt=5e-4, record_every=7
    )  # 2000 steps: 285 chunks and a remainder of 5
    g = as_arrays(PAPER_GA, F64)
    tr, m_tr = rollout_trace_jit(g, PLANT, SHORT, ctrl=CTRL, sim=sim)
    m = rollout_metrics_jit(g, PLANT, SHORT, ctrl=CTRL, sim=sim)
    # two programs: XLA may fuse (and so round) them differently; f̃_T, a difference of torque-sized
    # terms, then moves in its last bits relative to |τ| (5e-14 N·m here)
    assert bool(m.diverged) == bool(m_tr.diverged)
    for a, b in zip(m[:3], m_tr[:3]):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-12)
    assert tr.t.shape == (2000 // 7 + 1,) and float(tr.t[-1]) == pytest.approx(1.0)
    np.testing.assert_allclose(np.diff(np.asarray(tr.t[:-1])), 7 * 5e-4, rtol=1e-9)
    # every recorded max is a lower bound of the full-resolution max
    win = np.asarray(tr.t) >= 0.5 - 1e-12
    assert np.all(np.abs(np.asarray(tr.signals.e1))[win].max(axis=0) <= np.asarray(m.max_abs_e1) + 1e-15)


def _loops(jaxpr) -> int:
    """The scan and while loops of a jaxpr, nested ones included."""
    n = 0
    for eqn in jaxpr.eqns:
        n += eqn.primitive.name in ("scan", "while")
        for sub in jax.extend.core.jaxprs_in_params(eqn.params):
            n += _loops(sub)
    return n


def test_every_rollout_is_one_loop():
    """Metrics and trace mode, on the multirate grid (two segments) and in the sampled loop, each trace
    one loop, whose last iteration is the final sample: a program holds one copy of the step."""
    g = as_arrays(PAPER_GA, F64)
    task = as_arrays(Task(duration=4.0, eval_window=1.0), F64)
    digital = Controller(rate_hz=1000.0, sensors=jaxuw.Sensors(encoder_counts=16384, velocity_noise=0.05))
    for fn, ctrl in (
        (rollout_metrics, CTRL),
        (rollout_trace_jit.__wrapped__, CTRL),
        (rollout_metrics, digital),
        (rollout_trace_jit.__wrapped__, digital),
    ):
        jaxpr = jax.make_jaxpr(lambda: fn(g, PLANT, task, ctrl, SimSettings()))()
        assert _loops(jaxpr.jaxpr) == 1, fn


def test_metrics_mode_stores_no_trajectory():
    """The metrics rollout's outputs and scan carry have no time axis: memory is O(1) in duration."""
    g = as_arrays(PAPER_GA, F64)
    for dur in (1.0, 4.0):
        task = as_arrays(Task(duration=dur, eval_window=0.5), F64)
        shapes = jax.eval_shape(lambda: rollout_metrics(g, PLANT, task, CTRL, FAST))
        assert [s.shape for s in shapes[:4]] == [(2,), (2,), (), ()] and shapes.objectives is None
        with_terms = jax.eval_shape(lambda: rollout_metrics(g, PLANT, task, CTRL, FAST, objectives=True))
        assert {a.shape for a in jax.tree_util.tree_leaves(with_terms.objectives)} == {(2,)}
        for objectives in (False, True):  # the objective terms' sums are O(1) too
            jaxpr = jax.make_jaxpr(lambda: rollout_metrics(g, PLANT, task, CTRL, FAST, objectives))()
            n = int(dur / 5e-4)
            big = [v for eqn in jaxpr.jaxpr.eqns for v in eqn.outvars if any(d >= n for d in v.aval.shape)]
            assert all(v.aval.dtype == jnp.int32 and v.aval.ndim == 1 for v in big)  # only the step index


def test_rollout_matches_numpy_twin(rng):
    """The whole closed-loop rollout (RK4, windowed maxima, fitness) agrees with the NumPy twin: to 1e-9
    relative, or absolutely 1e-14 rad for max|e1| (e1 = φ − φ_d of an O(1) φ is known to ≈ 4e-16 rad,
    so a 7e-9-rad maximum can differ in its 7th digit between two roundings) and 1e-9 for max|f̃_T| and
    the fitness (f̃_T is a difference of torque-sized terms, |τ| up to 1e3 N·m here: known to ≈ 1e-12·|τ|;
    observed 4e-10 between the CLI's XLA compilation and the twin)."""
    batch = random_gains(rng, 3)
    task = Task(duration=0.4, eval_window=0.2)
    sim = SimSettings(policy="uniform", dt=1e-3)
    out = metrics_batch(as_arrays(batch, F64), PLANT, as_arrays(task, F64), ctrl=CTRL, sim=sim)
    gd = {k: np.asarray(getattr(batch, k), float) for k in ("K1", "K2", "psi", "mu", "B", "gamma")}
    me1, mft, fit, bad = twin.rollout_rk4(gd, task.duration, sim.dt, task.eval_window)
    np.testing.assert_array_equal(np.asarray(out.diverged), bad)
    ok = ~bad
    np.testing.assert_allclose(np.asarray(out.max_abs_e1)[ok], me1[ok], rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(np.asarray(out.max_abs_ftilde)[ok], mft[ok], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.asarray(out.fitness)[ok], fit[ok], rtol=1e-9, atol=1e-9)


@pytest.mark.slow
def test_simulate_api_does_not_flip_global_x64():
    import subprocess
    import sys

    code = (
        "import jax, jax.numpy as jnp, jaxuw; r = jaxuw.simulate('paper-ga', task=jaxuw.Task(duration=0.1, "
        "eval_window=0.1)); assert r.metrics['diverged'] is False; print(jnp.zeros(1).dtype, "
        "jax.config.jax_enable_x64)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["float32", "False"]


@pytest.mark.slow
def test_float32_option_runs_and_is_close():
    task = Task(duration=1.0, eval_window=0.5)
    r64 = jaxuw.simulate("paper-ga", task=task)
    r32 = jaxuw.simulate("paper-ga", task=task, sim=SimSettings(precision="float32"))
    assert not r32.diverged
    # observed 8e-4 on this 1-s run; float32's error grows with the horizon (docs/guide/accuracy.md)
    assert r32.fitness == pytest.approx(r64.fitness, rel=1e-2)


@pytest.mark.slow
def test_orchestration_settings_do_not_recompile_the_rollout():
    """The evaluator's settings (devices, adaptive_batch) are not simulation settings, record_every
    outside trace mode is normalised out of the jit key, and sim.max_speed is a traced leaf: no second
    compilation of the jitted batch rollout; a field that fixes shapes (dt) compiles."""
    import dataclasses

    import jaxuw

    cfg = jaxuw.from_dict(
        {"task": {"duration": 0.05, "eval_window": 0.02}, "sim": {"dt": 5e-4, "policy": "uniform"}}
    )
    batch = as_arrays(jaxuw.stack_gains([jaxuw.PAPER_GA]), F64)
    plant, task = as_arrays(cfg.plant, F64), as_arrays(cfg.task, F64)

    def fitness(c):
        return metrics_batch(batch, plant, task, ctrl=c.controller, sim=c.sim.program_key()).fitness

    first = fitness(cfg)
    size = metrics_batch._cache_size()
    other = cfg.replace(
        sim=dataclasses.replace(cfg.sim, record_every=7),
        evaluator=dataclasses.replace(cfg.evaluator, devices=1, adaptive_batch=False),
    )
    assert fitness(other) == first
    assert metrics_batch._cache_size() == size
    traced = cfg.replace(sim=dataclasses.replace(cfg.sim, max_speed=40.0))  # a leaf: no compile either
    assert fitness(traced) == first
    assert metrics_batch._cache_size() == size
    changed = cfg.replace(sim=dataclasses.replace(cfg.sim, dt=2.5e-4))  # fixes the step count: compiles
    fitness(changed)
    assert metrics_batch._cache_size() == size + 1
    # jaxuw.evaluate (the tuners' evaluator) gives the same fitness, and keeps its compiled evaluator
    assert jaxuw.evaluate(jaxuw.stack_gains([jaxuw.PAPER_GA]), cfg)["fitness"] == first


@pytest.mark.slow
def test_nominal_model_numbers_are_traced_leaves():
    """controller.mc_*/cc_* are pytree leaves: a new value reuses the compiled rollout, and a batch of
    controllers vmaps to the same fitness as each one alone."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    import jaxuw
    from jaxuw.sim.rollout import rollout_metrics
    from jaxuw.sim.simulate import as_arrays

    cfg = jaxuw.from_dict(
        {"task": {"duration": 0.05, "eval_window": 0.02}, "sim": {"dt": 5e-4, "policy": "uniform"}}
    )
    batch = jaxuw.stack_gains([jaxuw.PAPER_GA])
    plant_a, task_a = as_arrays(cfg.plant, jnp.float64), as_arrays(cfg.task, jnp.float64)

    def fitness(c):
        return metrics_batch(
            as_arrays(batch, jnp.float64), plant_a, task_a, ctrl=c.controller, sim=c.sim.program_key()
        ).fitness[0]

    base = fitness(cfg)
    size = metrics_batch._cache_size()
    other = cfg.replace(controller=dataclasses.replace(cfg.controller, mc_offset=2.5, cc_amplitude=0.25))
    moved = fitness(other)
    assert metrics_batch._cache_size() == size and moved != base
    leaves = jax.tree_util.tree_leaves(
        cfg.controller
    )  # mc_*, cc_* and the sensors' seed (tests/test_sampled.py)
    assert leaves == [2.0, 1.0, 1.0, 0.5, 0] and leaves[-1] is cfg.controller.sensors.seed
    g, plant, task = (as_arrays(x, jnp.float64) for x in (jaxuw.PAPER_GA, cfg.plant, cfg.task))
    ctrls = jax.tree_util.tree_map(lambda *v: jnp.asarray(v), cfg.controller, other.controller)
    fits = jax.jit(jax.vmap(lambda c: rollout_metrics(g, plant, task, c, cfg.sim).fitness))(ctrls)
    np.testing.assert_allclose(fits, [base, moved], rtol=1e-12)


@pytest.mark.slow
def test_a_metric_written_in_observe_reaches_both_clocks(monkeypatch):
    """What a sample is observed for is written once (:func:`jaxuw.sim.metrics.observe`): redefine one
    statistic there (max |e1| becomes Σ |e1| over the window) and the continuous and the sampled loop
    both report it, equal to the sum over their recorded window samples (every sample recorded)."""
    from jaxuw.sim import loop as L

    task = Task(duration=0.2, eval_window=0.1)
    cases = {
        "continuous": (CTRL, SimSettings(policy="uniform", dt=5e-4, record_every=1)),
        "sampled": (Controller(rate_hz=1000.0), SimSettings(record_every=10)),
    }
    g = as_arrays(PAPER_GA, F64)
    args = (PLANT, as_arrays(task, F64))
    expected = {}
    for name, (ctrl, sim) in cases.items():
        trace, _ = jax.jit(lambda g, ctrl=ctrl, sim=sim: jaxuw.rollout_trace(g, *args, ctrl, sim))(g)
        t, e1 = np.asarray(trace.t), np.abs(np.asarray(trace.signals.e1))
        assert len(t) == round(task.duration / (sim.dt if name == "continuous" else 1e-3)) + 1  # every sample
        expected[name] = e1[t >= task.duration - task.eval_window - 1e-12].sum(axis=0)
    original = L.observe

    def summed(obs, sig, in_window, *rest):
        new = original(obs, sig, in_window, *rest)
        if in_window is None:
            return new
        return new._replace(max_abs_e1=jnp.where(in_window, obs.max_abs_e1 + jnp.abs(sig.e1), obs.max_abs_e1))

    monkeypatch.setattr(L, "observe", summed)
    for name, (ctrl, sim) in cases.items():
        m = jax.jit(lambda g, ctrl=ctrl, sim=sim: rollout_metrics(g, *args, ctrl, sim))(g)
        np.testing.assert_allclose(np.asarray(m.max_abs_e1), expected[name], rtol=1e-12, err_msg=name)
