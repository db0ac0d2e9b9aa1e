"""The sampled-data loop (jaxuw.sim.sampled, docs/MODEL.md §6): convergence to the continuous loop, one
sample against a hand computation with the NumPy twin, torque limits, quantisation, noise seeds, delay,
the effort term, the PD baseline, batches, validation and the CLI."""

import dataclasses
import importlib.util
import json
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxuw
from jaxuw.config import Config, ConfigError, from_dict, to_dict
from jaxuw.config.controller import Actuators, Controller, Sensors
from jaxuw.config.params import PAPER_GA, PDGains, Plant, Task
from jaxuw.config.sim import SimSettings
from jaxuw.sim import scenarios
from jaxuw.sim.evaluator import PopulationEvaluator
from jaxuw.sim.rollout import rollout_metrics, rollout_trace
from jaxuw.sim.sampled import SampledLoop
from jaxuw.sim.simulate import as_arrays, stack_gains

from . import numpy_twin as twin
from .conftest import ROOT, SMALL_ARGS, cli, kill_mid_run, random_gains
from .test_tune import read_history

SHORT = Task(duration=2.0, eval_window=1.0)
NOISY = Sensors(position_noise=1e-4, velocity_noise=1e-3, encoder_counts=16384, seed=3)


def _cfg(task=SHORT, **ctrl):
    return Config().replace(task=task, controller=Controller(**ctrl))


def _run(cfg, gains=PAPER_GA, trace=False):
    return jaxuw.simulate(gains, config=cfg, trace=trace)


@pytest.mark.slow
def test_a_fast_sample_rate_approaches_the_continuous_loop():
    """No noise, no limits: the sampled loop converges to the continuous one as rate_hz grows (the held
    torque and the Euler updates are first order in T_s)."""
    ref = _run(Config().replace(task=SHORT, sim=SimSettings(policy="uniform", dt=2.5e-5)), trace=True)
    errs, do_errs = {}, {}
    want_do = np.array(ref.metrics["max_abs_do_error_window"])
    for rate in (1e4, 1e5):  # recorded every 2.5 ms, as the reference
        res = _run(_cfg(rate_hz=rate).replace(sim=SimSettings(dt=2.5e-5)), trace=True)
        np.testing.assert_allclose(res.trace["t"], ref.trace["t"], rtol=0, atol=1e-12)
        errs[rate] = np.abs(res.trace["phi"] - ref.trace["phi"]).max()
        do_errs[rate] = np.abs(np.array(res.metrics["max_abs_do_error_window"]) - want_do).max()
        np.testing.assert_allclose(
            res.metrics["max_abs_e1_window"], ref.metrics["max_abs_e1_window"], rtol=0.05
        )
    # first order: 10x closer at 10x the rate
    assert errs[1e5] < 2e-5 and errs[1e5] < 0.2 * errs[1e4], errs
    assert do_errs[1e5] < 0.2 * do_errs[1e4] and do_errs[1e5] < 0.2 * want_do.max(), (do_errs, want_do)


def _loop(gains=PAPER_GA, **ctrl):
    g = jaxuw.Gains(*(jnp.asarray(v, jnp.float64) for v in gains))
    return SampledLoop(g, Plant(), SHORT, Controller(rate_hz=1000.0, **ctrl), SimSettings())


def _twin_rates(gains=PAPER_GA):
    """The NumPy twin's continuous-time rates at t = 0, x(0)."""
    gd = {k: np.array([float(getattr(gains, k))]) for k in ("K1", "K2", "psi", "mu", "B")}
    gd["gamma"] = np.array([list(gains.gamma)])
    phi, dphi, W, e3 = twin.initial_state(gd)
    W = np.full_like(W, 0.01)  # a non-zero weight, so that the γ|e2|Ŵ term counts
    (_, _, dW, de3), (_, _, tau) = twin.closed_loop_rhs(0.0, phi, dphi, W, e3, gd)
    return W, e3, dW, de3, tau


@pytest.mark.parametrize("tau_max", [None, (5.0, 1.0)])
def test_one_sample_updates_the_weights_and_the_observer_by_one_euler_step(tau_max):
    """Ŵ₁ = Ŵ₀ + T_s dŴ/dt and ê3,₁ = ê3,₀ + T_s B/M_c (τ_applied − C_c φ̇ − f̂), with the rates of the
    independent NumPy twin at t = 0, and the observer seeing the clipped torque."""
    W, e3, dW, de3, tau = _twin_rates()
    loop = _loop(actuators=Actuators(tau_max))
    x0 = loop.x0._replace(ctrl=loop.x0.ctrl._replace(W=jnp.asarray(W[0].T)))
    s = loop.sample(jnp.asarray(0, jnp.int32), x0, None)
    ts = 1e-3
    applied = tau[0] if tau_max is None else np.clip(tau[0], -np.array(tau_max), np.array(tau_max))
    if tau_max is not None:
        assert np.all(np.abs(tau[0]) > tau_max)  # the limit is active here
    np.testing.assert_allclose(np.asarray(s.tau), applied, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(s.ctrl_next.W), (W[0] + ts * dW[0]).T, rtol=1e-11, atol=1e-15)
    mc = 2.0 + math.sin(0.0)
    want_e3 = e3[0] + ts * (
        de3[0] + PAPER_GA.B / mc * (applied - tau[0])
    )  # the observer sees the applied torque
    np.testing.assert_allclose(np.asarray(s.ctrl_next.e3hat), want_e3, rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(s.at_limit), np.zeros(2) if tau_max is None else np.ones(2))


#: the sampled loop three tests below share (its programs compiled once): 1 kHz, torque limits, noise
LIMITED = {"rate_hz": 1000.0, "actuators": Actuators((20.0, 8.0)), "sensors": NOISY}


@pytest.mark.slow
def test_the_torque_limit_holds_and_is_counted():
    cfg = _cfg(**LIMITED)
    res = _run(cfg, trace=True)
    assert np.all(np.abs(res.trace["tau"]) <= np.array([20.0, 8.0]))
    assert np.all(np.array(res.metrics["tau_peak"]) <= np.array([20.0, 8.0]))
    assert res.metrics["samples_at_limit"][1] > 0 and "samples_at_limit" in _run(cfg).metrics
    assert all(0 <= n <= 2000 for n in res.metrics["samples_at_limit"])


def test_quantisation_to_encoder_counts():
    loop = _loop(sensors=Sensors(encoder_counts=4096))
    phi = jnp.asarray([0.1234567, -2.7182818])
    q = 2 * math.pi / 4096
    y, dy = loop.measure(jnp.asarray(5, jnp.int32), phi, jnp.asarray([0.3, -0.2]))
    np.testing.assert_allclose(np.asarray(y), q * np.round(np.asarray(phi) / q), rtol=0, atol=1e-15)
    assert np.all(np.abs(np.asarray(y) - np.asarray(phi)) <= q / 2 + 1e-15)
    np.testing.assert_array_equal(np.asarray(dy), [0.3, -0.2])  # velocities are not quantised


@pytest.mark.slow
def test_noise_seeds_fix_the_run_and_a_vmap_over_seeds_equals_single_runs():
    cfg = _cfg(rate_hz=1000.0, sensors=NOISY)
    a, b = _run(cfg).metrics, _run(cfg).metrics
    assert a == b  # bit for bit
    other = _run(
        cfg.replace(
            controller=dataclasses.replace(cfg.controller, sensors=dataclasses.replace(NOISY, seed=4))
        )
    )
    assert other.metrics["fitness"] != a["fitness"]
    quiet = Sensors(encoder_counts=16384)
    q1 = _run(_cfg(rate_hz=1000.0, sensors=quiet)).metrics
    q2 = _run(_cfg(rate_hz=1000.0, sensors=dataclasses.replace(quiet, seed=9))).metrics
    assert q1 == q2  # without noise the seed changes nothing

    g = jaxuw.Gains(*(jnp.asarray(v, jnp.float64) for v in PAPER_GA))
    plant, task = as_arrays(Plant(), jnp.float64), as_arrays(SHORT, jnp.float64)

    def one(seed):
        ctrl = Controller(rate_hz=1000.0, sensors=dataclasses.replace(NOISY, seed=seed))
        return rollout_metrics(g, plant, task, ctrl, SimSettings())

    seeds = jnp.asarray([3, 4, 11], jnp.int32)
    batch = jax.jit(jax.vmap(one))(seeds)
    for i, s in enumerate([3, 4, 11]):  # the same noise; XLA's batched arithmetic rounds differently
        single = jax.jit(one)(jnp.asarray(s, jnp.int32))
        assert float(batch.fitness[i]) == pytest.approx(float(single.fitness), rel=1e-10)
        np.testing.assert_allclose(np.asarray(batch.max_abs_e1[i]), np.asarray(single.max_abs_e1), rtol=1e-10)
    assert float(jax.jit(one)(jnp.asarray(3, jnp.int32)).fitness) == a["fitness"]


@pytest.mark.slow
def test_vmap_over_gains_equals_single_rollouts(rng):
    gains = random_gains(rng, 3)
    cfg = _cfg(**LIMITED)
    batch = jaxuw.evaluate(gains, config=cfg)
    for i in range(3):
        gi = jaxuw.Gains(*(np.asarray(v)[i] for v in gains))
        m = _run(cfg, gi).metrics
        assert m["fitness"] == pytest.approx(float(batch["fitness"][i]), rel=1e-12, abs=0) or (
            math.isinf(m["fitness"]) and math.isinf(batch["fitness"][i])
        )


@pytest.mark.slow
def test_a_delay_holds_the_commands_back_by_whole_samples():
    g = jaxuw.Gains(*(jnp.asarray(v, jnp.float64) for v in PAPER_GA))
    plant, task = as_arrays(Plant(), jnp.float64), as_arrays(SHORT, jnp.float64)
    sim = SimSettings(record_every=10)  # a record every sample at 1 kHz (record_every·dt = 1 ms)
    tr0, _ = rollout_trace(g, plant, task, Controller(rate_hz=1000.0), sim)
    tr2, _ = rollout_trace(g, plant, task, Controller(rate_hz=1000.0, delay_samples=2), sim)
    np.testing.assert_array_equal(
        np.asarray(tr2.signals.tau[:2]), np.zeros((2, 2))
    )  # nothing has arrived yet
    np.testing.assert_array_equal(
        np.asarray(tr2.signals.tau[2]), np.asarray(tr0.signals.tau[0])
    )  # the first command


@pytest.mark.slow
def test_the_effort_term_adds_the_window_rms_torque():
    sim = SimSettings(record_every=10)
    base = Config().replace(task=SHORT, controller=Controller(rate_hz=1000.0), sim=sim)
    res = _run(base, trace=True)
    weighted = _run(base.replace(task=dataclasses.replace(SHORT, effort_weight=0.01)))
    t, tau = res.trace["t"], res.trace["tau"]
    window = (t >= SHORT.duration - SHORT.eval_window - 1e-12) & (t < SHORT.duration - 1e-12)
    rms = np.sqrt(np.mean(tau[window] ** 2, axis=0))
    assert weighted.metrics["fitness"] == pytest.approx(res.metrics["fitness"] + 0.01 * rms.sum(), rel=1e-12)
    # the continuous loop: the window's time-weighted RMS over its grid times (here every step is recorded)
    uniform = SimSettings(policy="uniform", dt=5e-4, record_every=1)
    cont = Config().replace(task=dataclasses.replace(SHORT, effort_weight=0.01), sim=uniform)
    m, tr = _run(cont), _run(cont, trace=True)
    plain = _run(Config().replace(task=SHORT, sim=uniform))
    assert m.metrics["fitness"] == pytest.approx(tr.metrics["fitness"], rel=1e-13)
    t, tau = tr.trace["t"], tr.trace["tau"]
    rms = np.sqrt(np.mean(tau[t >= SHORT.duration - SHORT.eval_window - 1e-12] ** 2, axis=0))
    assert m.metrics["fitness"] == pytest.approx(plain.metrics["fitness"] + 0.01 * rms.sum(), rel=1e-12)
    # the default multirate grid (one loop over its segments) adds the same term
    multi = _run(Config().replace(task=dataclasses.replace(SHORT, effort_weight=0.01)))
    assert multi.metrics["fitness"] - _run(Config().replace(task=SHORT)).metrics["fitness"] == pytest.approx(
        0.01 * rms.sum(), rel=1e-3
    )


@pytest.mark.slow
def test_the_pd_baseline_runs_under_the_same_rate_limits_and_sensors():
    cfg = _cfg(**LIMITED)
    pd = _run(cfg, PDGains(), trace=True)
    assert pd.config.controller.rate_hz == 1000.0 and pd.config.controller.kind == "pd"
    assert (
        np.all(np.abs(pd.trace["tau"]) <= np.array([20.0, 8.0])) and sum(pd.metrics["samples_at_limit"]) > 0
    )
    fast = _run(_cfg(rate_hz=1e5), PDGains(), trace=True)
    cont = _run(
        Config().replace(task=SHORT, sim=SimSettings(policy="uniform", dt=1e-4)), PDGains(), trace=True
    )
    assert np.abs(fast.trace["phi"] - cont.trace["phi"]).max() < 1e-5


@pytest.mark.slow
def test_n_links_and_scenarios_run_sampled(tmp_path):
    three = Config().replace(
        plant=Plant(m_dry=(2.0, 0.85, 0.5), length=(0.35, 0.31, 0.2), radius=(0.1, 0.1, 0.05)),
        task=Task(
            amplitude=(1.0, 1.0, 1.0),
            frequency=(0.5, 0.5, 0.5),
            phase=(0.0, 1.0, 2.0),
            offset=(0, 0, 0),
            dphi0=(0, 0, 0),
            duration=1.0,
            eval_window=0.5,
        ),
        controller=Controller(
            rate_hz=1000.0, n_nodes=16, actuators=Actuators((50.0, 20.0, 10.0)), sensors=NOISY
        ),
        gains=jaxuw.Gains(1.0, 19.0, 470.0, (0.5, 0.05, 0.05), 47.0, 27.0),
    )
    res = _run(three, three.gains, trace=True)
    assert not res.diverged and np.all(np.abs(res.trace["tau"]) <= np.array([50.0, 20.0, 10.0]))
    cfg = _cfg(task=Task(duration=1.0, eval_window=0.5), rate_hz=1000.0, sensors=NOISY)
    spec = {
        "scenario": [{"name": "slow", "current": {"base": 0.2}}, {"name": "fast", "current": {"base": 1.2}}]
    }
    sc = scenarios.from_spec(spec, cfg)
    out = PopulationEvaluator(cfg, 2, sc)(stack_gains([PAPER_GA, PAPER_GA]))
    assert out["scenario_fitness"].shape == (2, 2) and np.all(np.isfinite(out["scenario_fitness"]))
    for j, name in enumerate(("slow", "fast")):  # each scenario's column is that plant's single run
        plant = dataclasses.replace(
            cfg.plant, current=dataclasses.replace(cfg.plant.current, base=0.2 if name == "slow" else 1.2)
        )
        assert out["scenario_fitness"][0, j] == pytest.approx(
            _run(cfg.replace(plant=plant)).fitness, rel=1e-12
        )


@pytest.mark.slow
def test_the_gradient_surrogate_differentiates_the_sampled_loop():
    from jaxuw.sim.gradient import rollout_surrogate

    g = jaxuw.Gains(*(jnp.asarray(v, jnp.float64) for v in PAPER_GA))
    plant = as_arrays(Plant(), jnp.float64)
    task = as_arrays(Task(duration=0.5, eval_window=0.25), jnp.float64)
    ctrl = Controller(rate_hz=2000.0, actuators=Actuators((60.0, 30.0)))
    surrogate = lambda x: rollout_surrogate(x, plant, task, ctrl, SimSettings())  # noqa: E731
    (loss, m), grad = jax.jit(jax.value_and_grad(surrogate, has_aux=True))(g)
    assert np.isfinite(float(loss)) and all(np.all(np.isfinite(np.asarray(v))) for v in grad)
    h = 1e-4
    loss_at = jax.jit(lambda x: surrogate(x)[0])  # one program for both central-difference points
    up, dn = loss_at(g._replace(K2=g.K2 + h)), loss_at(g._replace(K2=g.K2 - h))
    assert float(grad.K2) == pytest.approx(float(up - dn) / (2 * h), rel=1e-3)


@pytest.mark.parametrize(
    "section,values,needle",
    [
        ("controller", {"rate_hz": -1}, "controller.rate_hz: must be >= 0 Hz"),
        (
            "controller",
            {"rate_hz": 1000, "delay_samples": -1},
            "controller.delay_samples: must be an integer >= 0",
        ),
        (
            "controller",
            {"rate_hz": 1000, "delay_samples": 1.5},
            "controller.delay_samples: must be an integer",
        ),
        ("actuators", {"tau_max": [20.0]}, "actuators.tau_max: must have 2 entries"),
        ("actuators", {"tau_max": [20.0, 0.0]}, "actuators.tau_max: must be > 0 N·m"),
        ("actuators", {"tau_max": 5}, "actuators.tau_max: must be a list of numbers"),
        ("sensors", {"position_noise": -1e-4}, "sensors.position_noise: must be >= 0 rad"),
        ("sensors", {"velocity_noise": -1}, "sensors.velocity_noise: must be >= 0 rad/s"),
        ("sensors", {"encoder_counts": 100.5}, "sensors.encoder_counts: must be an integer"),
        ("sensors", {"colour": 1}, "unknown key 'sensors.colour'"),
        ("fitness", {"effort_weight": -1}, "fitness.effort_weight: must be >= 0"),
        ("fitness", {"weight": 1}, "unknown key 'fitness.weight'"),
    ],
)
def test_bad_sampled_settings_name_the_field(section, values, needle):
    data = {section: values}
    if section in ("actuators", "sensors"):
        data["controller"] = {"rate_hz": 1000}
    with pytest.raises(ConfigError, match="^" + needle.replace("[", r"\[").replace(".", r"\.")):
        from_dict(data)


def test_rate_and_horizon_and_continuous_only_settings():
    with pytest.raises(ConfigError, match=r"^controller\.rate_hz: must give task\.duration"):
        from_dict({"controller": {"rate_hz": 0.01}})  # one period is 100 s, longer than the 60-s run
    with pytest.raises(ConfigError, match=r"^controller\.rate_hz: must give task\.duration"):
        from_dict({"controller": {"rate_hz": 7.0}, "task": {"duration": 1.1, "eval_window": 0.5}})
    with pytest.raises(ConfigError, match=r"^controller\.rate_hz: must be >= 1/task\.eval_window"):
        from_dict({"controller": {"rate_hz": 0.5}, "task": {"duration": 4.0, "eval_window": 1.0}})
    with pytest.raises(ConfigError, match=r"^actuators\.tau_max: needs the sampled controller"):
        from_dict({"actuators": {"tau_max": [20.0, 8.0]}})
    with pytest.raises(ConfigError, match=r"^sensors\.position_noise: needs the sampled controller"):
        from_dict({"sensors": {"position_noise": 1e-4}})


def test_the_toml_sections_round_trip():
    cfg = from_dict(
        {
            "controller": {"rate_hz": 1000, "delay_samples": 1},
            "actuators": {"tau_max": [20, 8]},
            "sensors": {"position_noise": 1e-4, "encoder_counts": 16384, "seed": 5},
            "fitness": {"effort_weight": 0.001},
        }
    )
    assert cfg.controller.actuators.tau_max == (20.0, 8.0) and cfg.controller.sensors.seed == 5
    assert cfg.task.effort_weight == 0.001
    d = to_dict(cfg)
    assert d["actuators"] == {"tau_max": [20.0, 8.0]} and d["fitness"] == {
        "effort_weight": 0.001,
        "terms": {},
    }
    assert "actuators" not in d["controller"] and "effort_weight" not in d["task"]
    assert from_dict(d) == cfg
    assert "actuators" not in to_dict(Config()) or to_dict(Config())["actuators"] == {}


DIGITAL_TOML = """
[controller]
rate_hz = 1000
[actuators]
tau_max = [20.0, 8.0]
[sensors]
position_noise = 1e-4
velocity_noise = 1e-3
encoder_counts = 16384
[task]
duration = 1.0
eval_window = 0.5
"""


@pytest.mark.slow
def test_cli_simulate_and_tune_a_sampled_loop(tmp_path, shared_runs):
    cfg = tmp_path / "digital.toml"
    cfg.write_text(DIGITAL_TOML)
    out = tmp_path / "sim"
    r = cli(["simulate", "--config", str(cfg), "--out", str(out)])
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert np.all(np.array(m["tau_peak"]) <= np.array([20.0, 8.0])) and "samples_at_limit" in m
    assert m["loop"]["rate_hz"] == 1000.0 and m["loop"]["tau_max"] == [20.0, 8.0]
    assert np.all(np.abs(np.load(out / "trace.npz")["tau"]) <= np.array([20.0, 8.0]))
    # a tune of a sampled loop (examples/digital.toml's 14-bit encoder): its best.json names the loop
    best = json.loads(open(os.path.join(shared_runs.digital, "best.json")).read())
    assert best["loop"]["sensors"]["encoder_counts"] == 16384 and math.isfinite(best["fitness"])
    r = cli(["simulate", "--config", str(cfg), "--set", "controller.rate_hz=-5"])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "controller.rate_hz" in r.stderr


@pytest.mark.slow
def test_every_tuner_tunes_a_sampled_loop(tmp_path):
    # examples/digital.toml on the canonical problem: random and cmaes run the sampled GA's program
    cfg = os.path.join(ROOT, "examples", "digital.toml")
    for method in ("random", "cmaes", "gradient"):
        out = tmp_path / method
        r = cli(["tune", "--config", cfg, *SMALL_ARGS, "--method", method, "--out", str(out)])
        assert r.returncode == 0, (method, r.stderr)
        best = json.loads((out / "best.json").read_text())
        assert (
            best["method"] == method and best["loop"]["rate_hz"] == 1000.0 and math.isfinite(best["fitness"])
        )


@pytest.mark.slow
def test_a_killed_sampled_tune_resumes_to_the_uninterrupted_result(tmp_path):
    # examples/digital.toml on the canonical problem (the shared digital run's program) for 30
    # generations, so that the kill after 2 lands mid-run
    cfg = os.path.join(ROOT, "examples", "digital.toml")
    args = ["tune", "--config", cfg, *SMALL_ARGS, "--generations", "30", "--seed", "5"]
    ref = tmp_path / "ref"
    assert cli([*args, "--out", str(ref)]).returncode == 0  # the uninterrupted run, in this process
    out = tmp_path / "cut"
    kill_mid_run(args, out)
    r = cli(["tune", "--resume", str(out), "--no-progress"])
    assert r.returncode == 0, r.stderr
    assert (out / "best.json").read_text() == (ref / "best.json").read_text()
    assert read_history(out / "history.csv") == read_history(ref / "history.csv")


@pytest.mark.slow
def test_the_digital_study_writes_its_report(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "digital_study", os.path.join(ROOT, "scripts", "digital_study.py")
    )
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study.main(["--quick", "--out", str(tmp_path)]) == 0  # in this process
    text = (tmp_path / "DIGITAL.md").read_text()
    for needle in (
        "## Every gain set under both settings",
        "| ideal-tuned | realistic |",
        "## Control rate sweep",
        "## Conclusions",
        "paper's GA gains",
    ):
        assert needle in text
    assert (tmp_path / "digital.png").stat().st_size > 10_000


def test_a_weight_bound_keeps_every_row_of_the_weights_inside_its_ball():
    """``controller.weight_bound``: after every sample's update each joint's ‖Ŵ_j‖₂ <= the bound (the
    paper's gains' rows grow past 0.2 on this task); a bound no row reaches gives the unbounded law's
    bits; a row outside the ball is scaled onto it."""
    from jaxuw.control.controller import project_weights

    W = jnp.array([[3.0, 4.0], [0.3, 0.4]])
    P = project_weights(W, 1.0)
    np.testing.assert_allclose(P[0], [0.6, 0.8], rtol=1e-15)  # scaled onto the ball
    np.testing.assert_array_equal(P[1], W[1])  # inside it: the same bits
    F = jnp.float64
    task = as_arrays(Task(duration=1.0, eval_window=0.5), F)
    g = as_arrays(PAPER_GA, F)

    def row_norms(ctrl):
        loop = SampledLoop(g, as_arrays(Plant(), F), task, ctrl, SimSettings())
        body = loop.body()

        def step(carry, k):
            carry, _ = body(carry, k)
            return carry, jnp.sqrt(jnp.sum(carry.x.ctrl.W**2, axis=-1))

        return jax.jit(
            lambda: jax.lax.scan(step, loop.carry(), jnp.arange(loop.grid.n + 1, dtype=jnp.int32))[1]
        )()

    free = row_norms(Controller(rate_hz=1000.0))
    assert float(free.max()) > 0.2
    bounded = row_norms(Controller(rate_hz=1000.0, weight_bound=0.1))
    assert float(bounded.max()) <= 0.1 * (1 + 1e-12)
    cfg = from_dict({"task": {"duration": 1.0, "eval_window": 0.5}, "controller": {"rate_hz": 1000.0}})
    wide = cfg.replace(controller=dataclasses.replace(cfg.controller, weight_bound=1e300))
    a, b = jaxuw.simulate(PAPER_GA, config=cfg).metrics, jaxuw.simulate(PAPER_GA, config=wide).metrics
    assert a["fitness"] == b["fitness"] and a["objectives"] == b["objectives"]


@pytest.mark.parametrize(
    "data,message",
    [
        ({"controller": {"weight_bound": 1.0}}, "controller.weight_bound: needs the sampled controller"),
        ({"controller": {"rate_hz": 1000.0, "weight_bound": 0.0}}, "controller.weight_bound: must be > 0"),
    ],
)
def test_a_bad_weight_bound_is_one_line(data, message):
    with pytest.raises(ConfigError, match="^" + message):
        from_dict(data)
