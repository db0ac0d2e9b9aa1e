"""The fast path: the fused RK4 kernel equals the generic step, and the multirate grid is what it says."""

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxuw
from jaxuw.config import ConfigError, from_dict
from jaxuw.config.controller import Controller
from jaxuw.config.params import PAPER_GA, PAPER_MANUAL, Plant, Task
from jaxuw.config.sim import SimSettings
from jaxuw.control.controller import NNDOState, rbf_centres
from jaxuw.model.numerics import sincos
from jaxuw.run.xla_setup import loops_are_one_kernel
from jaxuw.sim import kernel
from jaxuw.sim.closed_loop import ClosedLoopState, closed_loop_derivative
from jaxuw.sim.integrators import INTEGRATORS
from jaxuw.sim.rollout import (
    rollout_metrics,
    rollout_metrics_jit,
    rollout_trace_jit,
    steps_per_rollout,
    switched_stepper,
    time_grid,
)
from jaxuw.sim.simulate import as_arrays
from tests.conftest import metrics_batch, random_gains

F64 = jnp.float64
PLANT = as_arrays(Plant(), F64)
TASK = as_arrays(Task(duration=2.0, eval_window=1.0), F64)


def _random_state(rng, n_nodes=128):
    return ClosedLoopState(
        jnp.asarray(rng.uniform(-3, 3, 2)),
        jnp.asarray(rng.uniform(-2, 2, 2)),
        NNDOState(jnp.asarray(rng.normal(0, 0.5, (2, n_nodes))), jnp.asarray(rng.normal(0, 3, 2))),
    )


def _generic_step(integrator, g, plant, task, ctrl, centres, t, x, h=5e-4):
    """The generic step, ``INTEGRATORS[integrator]`` of :func:`closed_loop_derivative`, evaluated op by
    op: the reference of the one-step checks below, which compile only the fused step (the generic
    step's own compiled form equals it: test_rollout's jit-equals-eager and rollout checks)."""
    return INTEGRATORS[integrator](
        lambda s, y: closed_loop_derivative(s, y, g, plant, task, ctrl, centres), t, x, h
    )


@pytest.mark.parametrize(
    "do_error,integrator,store",
    [
        ("paper", "rk4", False),
        ("drag", "rk4", True),
        ("paper", "dp5", False),
        ("paper", "srk4", True),
        ("paper", "qsrk5", False),
        ("paper", "qsrk5", True),
    ],
)
@pytest.mark.slow
def test_one_step_equals_generic_rk4(rng, do_error, integrator, store):
    """At random states and times, for random gains, a plant with a current direction and a wave
    component and every calibration option changed (C_a, link inertia, weight, drag area), a task and
    nominal model off the paper's values: x⁺ and the stage-1 signals agree with
    rk4_step(closed_loop_derivative) to 1e-12; the same for the other tableaux against
    explicit_rk_step, with and without stored stage values."""
    ctrl = Controller(do_error=do_error, mc_offset=2.5, mc_amplitude=0.7, cc_offset=1.2, cc_amplitude=0.3)
    plant = as_arrays(
        Plant(
            current=jaxuw.Current(direction=0.4, oscillation_amplitude=0.2, oscillation_frequency=1.3),
            ca=0.6,
            inertia_factor=1.0 / 12.0,
            net_weight=0.5,
            drag_area="disc",
        ),
        F64,
    )
    task = as_arrays(
        Task(
            amplitude=(2.0, 1.0),
            frequency=(0.7, 0.3),
            phase=(0.2, 1.1),
            offset=(0.3, -0.4),
            duration=2.0,
            eval_window=1.0,
        ),
        F64,
    )
    centres = jnp.asarray(rbf_centres(ctrl, 2))
    fast = jax.jit(
        lambda g, t, x: kernel.FusedStepper(
            g, plant, task, ctrl, centres, integrator, store_stage_values=store
        )(t, x, 5e-4)
    )
    batch = random_gains(rng, 6)
    for i in range(6):
        g = as_arrays(jax.tree_util.tree_map(lambda a: a[i], batch), F64)
        t, x = float(rng.uniform(0, 60)), _random_state(rng)
        (xa, sa), (xb, sb) = fast(g, t, x), _generic_step(integrator, g, plant, task, ctrl, centres, t, x)
        for a, b in zip(jax.tree_util.tree_leaves((xa, sa)), jax.tree_util.tree_leaves((xb, sb))):
            scale = max(1.0, float(jnp.max(jnp.abs(b))))
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-12 * scale)


OPTIONS = {  # every SUPPORTED field of kernel.FUSED_FIELDS not already changed in the test above
    "plant-numbers": (
        dict(m_dry=(9.0, 4.0), length=(0.9, 0.7), radius=(0.12, 0.08), rho=1025.0, g=9.78, cd=1.1),
        {},
        {},
    ),
    "current-step": (dict(current=jaxuw.Current(base=0.2, step=0.8, step_time=20.0, steepness=2.0)), {}, {}),
    "centres": ({}, {}, dict(n_nodes=64, centre_low=-2.0, centre_high=3.0)),
    "waypoints": (
        {},
        dict(
            trajectory="waypoints",
            waypoint_t=(0.0, 10.0, 30.0, 60.0),
            waypoint_phi=((0.0, 0.5), (1.0, -0.5), (-1.0, 1.0), (0.0, 0.0)),
        ),
        {},
    ),
    "float32": ({}, {}, {}),
}


@pytest.mark.slow
@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_one_step_equals_generic_for_each_supported_option(rng, option):
    """The fused step equals the generic step (one QSRK5 step, stored stage values) for each option of
    :data:`jaxuw.sim.kernel.FUSED_FIELDS` marked supported that the test above leaves at its default:
    the plant's numbers, the current's step, the network's size and centre range, a waypoint
    trajectory, and float32 (to 1e-4 of the scale: float32's rounding over one step)."""
    from jaxuw.model.task import prepare

    plant_kw, task_kw, ctrl_kw = OPTIONS[option]
    dt = jnp.float32 if option == "float32" else F64
    ctrl = Controller(**ctrl_kw)
    plant = as_arrays(Plant(**plant_kw), dt)
    task = prepare(as_arrays(Task(duration=2.0, eval_window=1.0, **task_kw), dt))
    centres = jnp.asarray(rbf_centres(ctrl, 2), dt)
    assert kernel.applies(Plant(**plant_kw), ctrl, SimSettings(integrator="qsrk5"))
    fast = jax.jit(lambda g, t, x: kernel.FusedStepper(g, plant, task, ctrl, centres, "qsrk5")(t, x, 5e-4))
    batch = random_gains(rng, 3)
    tol = 1e-4 if option == "float32" else 1e-12
    for i in range(3):
        g = as_arrays(jax.tree_util.tree_map(lambda a: a[i], batch), dt)
        x = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dt), _random_state(rng, ctrl.n_nodes))
        t = jnp.asarray(rng.uniform(0, 60), dt)
        (xa, sa), (xb, sb) = fast(g, t, x), _generic_step("qsrk5", g, plant, task, ctrl, centres, t, x)
        for a, b in zip(jax.tree_util.tree_leaves((xa, sa)), jax.tree_util.tree_leaves((xb, sb))):
            scale = max(1.0, float(jnp.max(jnp.abs(b))))
            np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=tol * scale)


@pytest.mark.slow
@pytest.mark.parametrize("store", [False, True])
def test_switched_step_equals_the_fixed_step(rng, store):
    """The switched step (``FusedStepper`` with a tuple of methods: the multirate grid's one loop body),
    with its tableau chosen at run time, equals the fixed step of that method and its time table
    holds the fixed table's columns, stage by stage, to 1e-13 (the same products a·h, summed in the
    same order; XLA may fuse the two programs differently)."""
    ctrl = Controller()
    centres = jnp.asarray(rbf_centres(ctrl, 2))
    names = ("srk4", "qsrk5")

    @jax.jit
    def both(g, t, x, h, method):
        one = kernel.FusedStepper(g, PLANT, TASK, ctrl, centres, names, store_stage_values=store)
        fixed = [
            kernel.FusedStepper(g, PLANT, TASK, ctrl, centres, n, store_stage_values=store) for n in names
        ]
        return (
            one(t, x, h, None, method),
            [f(t, x, h) for f in fixed],
            one.time_table(t, h, method),
            [f.time_table(t, h) for f in fixed],
        )

    batch = random_gains(rng, 3)
    for i in range(3):
        g = as_arrays(jax.tree_util.tree_map(lambda a: a[i], batch), F64)
        t, x = float(rng.uniform(0, 60)), _random_state(rng)
        for m, (name, h) in enumerate(zip(names, (2.5e-3, 5e-4))):
            got, fixed, table, tables = both(g, t, x, h, m)
            for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(fixed[m])):
                scale = max(1.0, float(jnp.max(jnp.abs(b))))
                np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-13 * scale)
            tab = kernel.TABLEAUX[name]
            nodes = sorted(set(tab.c))
            want = np.asarray(tables[m])[:, [nodes.index(c) for c in tab.c]]
            np.testing.assert_allclose(np.asarray(table), want, rtol=1e-15, atol=1e-15)


def test_signals_alone_are_the_full_steps_signals(rng):
    """``step.signals(t, x)`` (the first stage alone, which shapes trace mode's records) gives bit for
    bit the signals at (t, x) of a full step ``step(t, x, h)`` (h > 0, so that a later stage's
    signals, at another state, would differ), fixed and switched, each compiled on its own."""
    ctrl = Controller()
    centres = jnp.asarray(rbf_centres(ctrl, 2))
    methods = ("rk4", ("srk4", "qsrk5"))
    make = lambda g, m: kernel.FusedStepper(g, PLANT, TASK, ctrl, centres, m)  # noqa: E731
    alone = jax.jit(lambda g, t, x: [make(g, m).signals(t, x) for m in methods])
    full = jax.jit(lambda g, t, x: [make(g, m)(t, x, 2.5e-3)[1] for m in methods])
    batch = random_gains(rng, 2)
    for i in range(2):
        g = as_arrays(jax.tree_util.tree_map(lambda a: a[i], batch), F64)
        t, x = float(rng.uniform(0, 60)), _random_state(rng)
        for a, b in zip(jax.tree_util.tree_leaves(alone(g, t, x)), jax.tree_util.tree_leaves(full(g, t, x))):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


#: the multirate rollout several tests below share (one compiled program): 4 s, SRK4 at 2.5 ms to 2.5 s,
#: then QSRK5 at 0.5 ms, for three well-conditioned gain sets (a mild one beside the paper's two)
MULTIRATE_TASK = as_arrays(Task(duration=4.0, eval_window=1.0), F64)
MULTIRATE_SIM = SimSettings(switch_margin=0.5)
MILD = jaxuw.Gains(K1=5.0, K2=30.0, psi=100.0, gamma=(0.3, 0.1), mu=20.0, B=50.0)
MULTIRATE_BATCH = as_arrays(jaxuw.stack_gains([PAPER_GA, PAPER_MANUAL, MILD]), F64)


@pytest.mark.slow
def test_one_loop_equals_one_loop_per_segment(rng):
    """The multirate grid as one loop with a switched step (``sim.one_loop``, default) gives the
    metrics of one loop per segment: within 1e-9 relative (1e-12 absolute) for well-conditioned gains,
    over 4 s (SRK4 at 2.5 ms to 2.5 s, then QSRK5 at 0.5 ms), for a vmapped batch (the GA's path)."""
    task, batch = MULTIRATE_TASK, MULTIRATE_BATCH
    out = {}
    for one in (True, False):
        sim = dataclasses.replace(MULTIRATE_SIM, one_loop=one)
        assert [seg.integrator for seg in time_grid(task, sim)] == ["srk4", "qsrk5"]
        out[one] = metrics_batch(batch, PLANT, task, ctrl=Controller(), sim=sim)
        took = switched_stepper(
            as_arrays(PAPER_GA, F64), PLANT, task, Controller(), sim, time_grid(task, sim)
        )
        assert (took is not None) == one  # the one-loop path is the one taken
    for a, b in zip(out[True], out[False]):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-9, atol=1e-12)


def _fused_instructions(compiled_text: str) -> int:
    """HLO instructions inside the fusions that the (first) while loop's body calls."""
    import re

    comps = dict(re.findall(r"\n(%[\w.\-]+) [^\n]*\{\n(.*?)\n\}", compiled_text, re.S))
    body = comps[
        re.search(r"while\(%[\w.]+\), condition=%[\w.\-]+, body=(%[\w.\-]+)", compiled_text).group(1)
    ]
    return sum(len(comps[c].split("\n")) for c in re.findall(r"fusion\(.*?calls=(%[\w.\-]+)", body))


@pytest.mark.slow
def test_stored_stage_values_cut_the_fused_arithmetic(rng, monkeypatch):
    """What ``store_stage_values`` is for: XLA copies each stage's cheap scalar chain into every fusion
    that reads it; stored, the loop body of a QSRK5 rollout of two chromosomes holds at most 0.75×
    the fused instructions (19 400 → 11 900 at the time of writing). Fails if XLA stops copying (then
    the option is useless) or stops honouring the stored values."""
    gains = as_arrays(random_gains(rng, 2), F64)
    sim = SimSettings(policy="uniform", integrator="qsrk5", dt=2.5e-4)
    counts = {}
    for store in (False, True):
        s = dataclasses.replace(sim, stage_values="stored" if store else "recomputed")
        fn = jax.jit(jax.vmap(lambda g: rollout_metrics(g, PLANT, TASK, Controller(), s)))
        counts[store] = _fused_instructions(fn.lower(gains).compile().as_text())
    assert counts[True] <= 0.75 * counts[False], counts


@pytest.mark.slow
def test_library_process_without_loop_kernels_gives_the_same_fitness():
    """The library's default process (no XLA options: each fusion dispatched, stage values not stored)
    and this suite's CLI-like process (one kernel per loop, stored values) agree to 1e-9 relative on
    the multirate rollout the tests above share (4 s: SRK4 steps to 2.5 s, then QSRK5) of three
    well-conditioned gain sets, or 1e-10 absolute (f̃_T is a difference of torque-sized terms, known to ≈ 1e-12·|τ|)."""
    import json
    import subprocess
    import sys

    code = (
        "import json, jax; jax.config.update('jax_enable_x64', True)\n"
        "import jaxuw, numpy as np\n"
        "from jaxuw.run.xla_setup import loops_are_one_kernel\n"
        "from jaxuw.config.params import Plant, Task, PAPER_GA, PAPER_MANUAL\n"
        "from jaxuw.config.controller import Controller\n"
        "from jaxuw.config.sim import SimSettings\n"
        "from jaxuw.sim.rollout import rollout_metrics\n"
        "from jaxuw.sim.simulate import as_arrays\n"
        "assert not loops_are_one_kernel()\n"
        "F = jax.numpy.float64\n"
        "mild = jaxuw.Gains(K1=5.0, K2=30.0, psi=100.0, gamma=(0.3, 0.1), mu=20.0, B=50.0)\n"
        "g = as_arrays(jaxuw.stack_gains([PAPER_GA, PAPER_MANUAL, mild]), F)\n"
        "plant, task = as_arrays(Plant(), F), as_arrays(Task(duration=4.0, eval_window=1.0), F)\n"
        "sim = SimSettings(switch_margin=0.5)\n"
        "m = jax.jit(jax.vmap(lambda g: rollout_metrics(g, plant, task, Controller(), sim)))(g)\n"
        "print(json.dumps([np.asarray(a, float).tolist() for a in m]))\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    if not loops_are_one_kernel():  # this process has the CLI's options (tests/conftest.py) …
        pytest.skip("JAXUW_LOOP_KERNEL=0 or an XLA_FLAGS of your own: this process has no one-kernel loops")
    theirs = json.loads(r.stdout.strip().splitlines()[-1])
    ours = metrics_batch(MULTIRATE_BATCH, PLANT, MULTIRATE_TASK, ctrl=Controller(), sim=MULTIRATE_SIM)
    for a, b in zip(ours, theirs):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-9, atol=1e-10)


@pytest.mark.slow
def test_rollout_equals_generic_kernel():
    """Whole rollouts (uniform grid, 2 s) of well-conditioned gains: kernel vs generic within 1e-9
    relative or 1e-12 absolute (rad, N·m): 20 000 steps of last-bit differences (the kernel's
    polynomial ``sincos`` against libm's) reach ~4e-13 rad on a 1e-4-rad max|e1|."""
    batch = jaxuw.stack_gains([PAPER_GA, PAPER_MANUAL])
    out = {}
    for k in ("auto", "generic"):
        sim = SimSettings(policy="uniform", kernel=k)
        out[k] = metrics_batch(as_arrays(batch, F64), PLANT, TASK, ctrl=Controller(), sim=sim)
    for a, b in zip(out["auto"], out["generic"]):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_kernel_vmap_equals_single():
    """vmap(rollout)(batch)[i] equals rollout(batch[i]) on the fast path (multirate, 4 s), for gain
    sets that do not amplify last-bit differences (the batched and single programs round differently)."""
    task, sim, batch = MULTIRATE_TASK, MULTIRATE_SIM, MULTIRATE_BATCH
    assert len(time_grid(Task(duration=4.0, eval_window=1.0), sim)) == 2
    out = metrics_batch(batch, PLANT, task, ctrl=Controller(), sim=sim)
    for i in range(3):
        gi = jax.tree_util.tree_map(lambda a: a[i], batch)
        single = rollout_metrics_jit(gi, PLANT, task, ctrl=Controller(), sim=sim)
        for a, b in zip(jax.tree_util.tree_leaves(out), jax.tree_util.tree_leaves(single)):
            np.testing.assert_allclose(np.asarray(a)[i], np.asarray(b), rtol=1e-8)


def test_kernel_applies_only_where_it_is_exact():
    s = SimSettings()
    assert kernel.applies(Plant(), Controller(), s)
    assert not kernel.applies(Plant(), Controller(), dataclasses.replace(s, kernel="generic"))
    assert not kernel.applies(Plant(), Controller(kind="pd"), s)
    assert not kernel.applies(Plant(), Controller(centres="halton"), s)
    assert not kernel.applies(Plant(drag_model="strip"), Controller(), s)
    assert not kernel.applies(
        Plant(m_dry=(1.0, 1.0, 1.0), length=(0.3,) * 3, radius=(0.1,) * 3), Controller(), s
    )
    assert not kernel.applies(Plant(), Controller(), dataclasses.replace(s, integrator="heun"))


def test_multirate_grid_of_the_paper_scenario():
    """60 s, window 10 s, margin 2 s: SRK4 at 2.5 ms to 48 s, then QSRK5 at 0.5 ms; uniform: RK4 at 0.1 ms."""
    coarse, fine = time_grid(Task(), SimSettings())
    assert (coarse.integrator, coarse.h, coarse.n, coarse.k_window) == (
        "srk4",
        2.5e-3,
        19200,
        19200,
    )  # no coarse sample in the window
    assert (fine.integrator, fine.h, fine.k0, fine.n) == ("qsrk5", 5e-4, 96000, 24000)
    assert fine.k0 + fine.k_window == 100000  # first window sample at t = 50 s, as on the uniform grid
    assert steps_per_rollout(Task(), SimSettings()) == 43200
    (uniform,) = time_grid(Task(), SimSettings(policy="uniform"))
    assert (uniform.integrator, uniform.h, uniform.n, uniform.k_window) == ("rk4", 1e-4, 600000, 500000)
    # no room for a coarse step before the window: one segment of window steps
    (only,) = time_grid(Task(duration=2.0, eval_window=1.0), SimSettings())
    assert (only.integrator, only.h, only.n, only.k_window) == ("qsrk5", 5e-4, 4000, 2000)


@pytest.mark.slow
def test_coarse_integrator_is_the_step_before_the_margin():
    """``sim.coarse_integrator`` sets the coarse segment's method, ``sim.window_integrator`` the window's
    (each changes the fitness when changed);
    under ``uniform`` only ``sim.integrator`` exists. The default (SRK4 2.5 ms, then QSRK5 0.5 ms) is within
    the guard's 1e-3 of uniform DP5 at 0.25 ms on the shared 4-s multirate rollout (a 0.5-s margin)."""
    mixed = MULTIRATE_SIM
    assert [
        s.integrator
        for s in time_grid(
            Task(), SimSettings(policy="uniform", coarse_integrator="euler", window_integrator="heun")
        )
    ] == ["rk4"]
    task, g = MULTIRATE_TASK, MULTIRATE_BATCH
    sims = {
        "mixed": mixed,
        "euler": dataclasses.replace(mixed, coarse_integrator="euler"),
        "heun": dataclasses.replace(mixed, window_integrator="heun"),
        "uniform": dataclasses.replace(mixed, policy="uniform", integrator="dp5", dt=2.5e-4),
    }
    fit = {
        k: np.asarray(metrics_batch(g, PLANT, task, ctrl=Controller(), sim=s).fitness)
        for k, s in sims.items()
    }
    np.testing.assert_allclose(fit["mixed"], fit["uniform"], rtol=1e-3)
    assert np.all(np.abs(fit["euler"] / fit["uniform"] - 1) > 1e-5), fit  # the coarse method is used
    assert np.all(np.abs(fit["heun"] / fit["mixed"] - 1) > 1e-5), fit  # and the window method


def test_multirate_settings_are_validated():
    with pytest.raises(ConfigError, match="sim.coarse_dt"):
        from_dict({"sim": {"coarse_dt": 0.0}})
    # the coarse step is the largest whole multiple of window_dt not above coarse_dt
    coarse, _ = time_grid(Task(), SimSettings(window_dt=3e-4, coarse_dt=2e-3))
    assert coarse.h == pytest.approx(1.8e-3) and coarse.n == 26666
    assert (
        len(time_grid(Task(), SimSettings(window_dt=1.5e-3, coarse_dt=2e-3))) == 1
    )  # 2 ms holds no 2 steps of 1.5 ms
    for bad, field in (
        ({"policy": "adaptive"}, "sim.policy"),
        ({"coarse_integrator": "rk5"}, "sim.coarse_integrator"),
        ({"window_integrator": "rk5"}, "sim.window_integrator"),
        ({"switch_margin": -1.0}, "sim.switch_margin"),
        ({"window_dt": 0.0}, "sim.window_dt"),
        ({"window_dt": 7e-4}, "sim.window_dt: must be in"),
    ):
        with pytest.raises(ConfigError, match=field):
            from_dict({"sim": bad})
    from_dict({"sim": {"window_dt": 7e-4, "policy": "uniform"}})  # the uniform grid never uses it


@pytest.mark.slow
def test_multirate_trace_samples_and_torque_statistics():
    """A multirate trace with a switch time off a record multiple (margin 0.123 s) samples the fine
    part at the uniform trace's times; its metrics equal the metrics rollout; its time-weighted torque
    RMS and peak are those of the uniform trace within 5e-3 (the coarse part samples τ every 2.5 ms)."""
    task = Task(duration=2.5, eval_window=0.5)
    sims = {p: SimSettings(policy=p, switch_margin=0.123, record_every=50) for p in ("multirate", "uniform")}
    g = as_arrays(PAPER_GA, F64)
    tr, m = rollout_trace_jit(g, PLANT, as_arrays(task, F64), ctrl=Controller(), sim=sims["multirate"])
    tu, _ = rollout_trace_jit(g, PLANT, as_arrays(task, F64), ctrl=Controller(), sim=sims["uniform"])
    window = time_grid(task, sims["multirate"])[1]
    t_switch = window.k0 * window.h
    assert t_switch == pytest.approx(1.875)  # the last 2.5-ms grid time before 2.5 − 0.5 − 0.123 s
    tm_, tu_ = np.asarray(tr.t), np.asarray(tu.t)
    np.testing.assert_allclose(tm_[tm_ >= t_switch], tu_[tu_ >= t_switch], atol=1e-12)  # same sample times
    assert np.all(np.diff(tm_) > 0)
    mm = rollout_metrics_jit(g, PLANT, as_arrays(task, F64), ctrl=Controller(), sim=sims["multirate"])
    np.testing.assert_allclose(float(m.fitness), float(mm.fitness), rtol=1e-9)
    # 1e-3 at 2 ms; the 2.5-ms coarse grid samples the start-up transient's peak more coarsely (2.7e-3)
    np.testing.assert_allclose(np.asarray(tr.tau_rms), np.asarray(tu.tau_rms), rtol=5e-3)
    np.testing.assert_allclose(np.asarray(tr.tau_peak), np.asarray(tu.tau_peak), rtol=5e-3)


LIGHT = {
    "plant": {"m_dry": [1.6, 0.68], "ca": 0.7},
    "task": {"duration": 4.0, "eval_window": 0.5},
    "sim": {"switch_margin": 0.2},
}


@pytest.mark.slow
def test_a_multirate_blow_up_is_never_scored_as_a_bad_controller():
    """A lighter arm (m_dry × 0.8, C_a = 0.7, inside the robust study's ranges) at the stiffest corner
    of the GA box (K2 = B = 511) and at all-511: SRK4 at 2.5 ms is past its stability bound there (at
    2 ms only the first was) and the raw multirate rollouts blow up, while the uniform 0.1-ms rollouts
    are fine. evaluate, simulate and the GA's evaluator rerun such a member on the uniform grid, so
    the verdict is the uniform one."""
    from jaxuw.opt import ga as GA
    from jaxuw.sim.evaluator import PopulationEvaluator
    from jaxuw.sim.simulate import uniform_policy

    cfg = from_dict(LIGHT)
    genes = np.array([[1, 511, 470, 288, 29, 47, 511], [511] * 7, [1, 19, 470, 288, 29, 47, 27]])
    batch = GA.genes_to_gains(genes, jaxuw.GASettings())
    ev = PopulationEvaluator(cfg, 3)
    got = ev(batch)
    # the hazard is real: the two high-gain members diverged under multirate and were re-run
    assert ev.n_fallback == 2 and not got["diverged"].any()
    ref = jaxuw.evaluate(batch, uniform_policy(cfg))
    assert not ref["diverged"].any()
    out = jaxuw.evaluate(batch, cfg)
    assert not out["diverged"].any()
    np.testing.assert_allclose(out["fitness"][:2], ref["fitness"][:2], rtol=1e-9)
    np.testing.assert_allclose(got["fitness"], out["fitness"], rtol=1e-6)  # the paper gains: no fallback
    corner = jaxuw.Gains(K1=1.0, K2=511.0, psi=470.0, gamma=(288 / 512, 29 / 512), mu=47.0, B=511.0)
    sim = jaxuw.simulate(corner, config=cfg)
    assert sim.metrics["stability_fallback"] and not sim.diverged
    from jaxuw.cli.simulate_cmd import format_summary

    assert "(diverged there: stability fallback to uniform rk4 at 0.0001 s)" in format_summary(sim)


def test_sincos_matches_numpy():
    """The kernel's polynomial (sin, cos) is within 2 ulp (of 1) of libm's over |x| <= 1e6 (the time
    table's arguments ω t + phase too: 1e6 rad is 1e5 s at 10 rad/s), and NaN for non-finite input."""
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [rng.uniform(-r, r, 50_000) for r in (1.0, 10.0, 1e3, 1e5, 1e6)]
        + [np.arange(-64, 65) * np.pi / 4, [0.0, 1e-300, np.pi / 4, -np.pi / 4]]
    )
    s, c = jax.jit(sincos)(x)
    assert np.abs(np.asarray(s) - np.sin(x)).max() <= 2.3e-16
    assert np.abs(np.asarray(c) - np.cos(x)).max() <= 2.3e-16
    s, c = jax.jit(sincos)(np.array([np.nan, np.inf, -np.inf]))
    assert np.isnan(np.asarray(s)).all() and np.isnan(np.asarray(c)).all()


@pytest.mark.parametrize("trajectory", ["sine", "waypoints"])
def test_time_table_is_the_model_functions_at_the_stage_times(trajectory):
    """``step.time_table(t, h)`` holds φ_d, φ̇_d, φ̈_d, M_c, C_c and v_w of the model's own functions
    at t + c_i h for the tableau's distinct nodes (to the rounding of an argument ωt + p of up to 60 rad:
    4 ulp of (1 + t) times the value's scale), for a current with a
    direction and a wave, a nominal model and a task off the paper's values, and a waypoint spline."""
    from jaxuw.control.controller import nominal_model
    from jaxuw.model.plant import water_current
    from jaxuw.model.task import desired_trajectory, prepare
    from jaxuw.sim.tableau import TABLEAUX

    ctrl = Controller(mc_offset=2.5, mc_amplitude=0.7, cc_offset=1.2, cc_amplitude=0.3)
    plant = as_arrays(
        Plant(current=jaxuw.Current(direction=0.4, oscillation_amplitude=0.2, oscillation_frequency=1.3)), F64
    )
    if trajectory == "sine":
        task = Task(amplitude=(2.0, 1.0), frequency=(0.7, 0.3), phase=(0.2, 1.1), offset=(0.3, -0.4))
    else:
        task = Task(
            trajectory="waypoints",
            waypoint_t=(0.0, 10.0, 30.0, 60.0),
            waypoint_phi=((0.0, 0.5), (1.0, -0.5), (-1.0, 1.0), (0.0, 0.0)),
        )
    task = prepare(as_arrays(task, F64))
    centres = jnp.asarray(rbf_centres(ctrl, 2))
    for name, tab in TABLEAUX.items():
        step = kernel.FusedStepper(as_arrays(PAPER_GA, F64), plant, task, ctrl, centres, name)
        for t, h in ((0.0, 5e-4), (33.99975, 2.5e-4), (57.3, 1e-4)):
            table = np.asarray(jax.jit(step.time_table)(t, h))
            nodes = sorted(set(tab.c))
            assert table.shape == (10, len(nodes))
            for i, c in enumerate(nodes):
                ti = jnp.asarray(t, F64) + c * h
                ref = desired_trajectory(task, ti)
                mc, cc = nominal_model(ctrl, ti)
                want = np.concatenate(
                    [
                        np.ravel(np.stack([ref.phi, ref.dphi, ref.ddphi])),
                        [mc, cc],
                        np.asarray(water_current(plant.current, ti)),
                    ]
                )
                tol = 4 * np.finfo(float).eps * (1.0 + t) * max(1.0, np.abs(want).max())
                np.testing.assert_allclose(table[:, i], want, rtol=0, atol=tol)


@pytest.mark.slow
def test_carried_time_table_equals_the_table_computed_in_the_step(monkeypatch):
    """The rollout carries each step's time table from the step before; a rollout whose step has no
    carried table (``has_time_table`` off: the step computes it inside) gives the same metrics, on the default multirate
    grid (SRK4 and QSRK5 segments) and in trace mode."""
    task = as_arrays(Task(duration=3.0, eval_window=1.0), F64)
    sim = SimSettings(switch_margin=0.5, one_loop=False)  # make_body's carried table (the one loop's: above)
    g = as_arrays(PAPER_MANUAL, F64)
    carried = rollout_metrics_jit(g, PLANT, task, ctrl=Controller(), sim=sim)
    tr_carried, _ = rollout_trace_jit(g, PLANT, task, ctrl=Controller(), sim=sim)
    monkeypatch.setattr(kernel.FusedStepper, "has_time_table", False)  # the step computes its own table
    in_step = jax.jit(rollout_metrics_jit.__wrapped__)(g, PLANT, task, ctrl=Controller(), sim=sim)
    tr_in_step, _ = jax.jit(rollout_trace_jit.__wrapped__)(g, PLANT, task, ctrl=Controller(), sim=sim)
    for a, b in zip(carried, in_step):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.asarray(tr_carried.phi), np.asarray(tr_in_step.phi), rtol=0, atol=1e-13)
