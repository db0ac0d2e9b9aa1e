"""jaxuw's program cache (jaxuw.run.compile_cache): the GA evaluator's compiled programs are stored
under a key of everything they are built from and loaded instead of traced by the next identical run,
with the same fitness bits; anything else in the key, a broken entry or a full disk only costs a
compilation."""

import json
import os

import jax
import numpy as np
import pytest

from jaxuw.config import from_dict
from jaxuw.opt import ga as GA
from jaxuw.run import compile_cache
from jaxuw.sim.evaluator import PopulationEvaluator
from tests.conftest import ROOT, cli, run_cli

GENES = np.array([[1, 19, 470, 288, 29, 47, 27], [221, 230, 508, 197, 478, 378, 463], [511] * 7])
#: a short task on the uniform 0.5-ms RK4 grid (the canonical problem's grid: the cheapest of the evaluator's
#: programs to compile, as these tests compile afresh on purpose)
SHORT = {
    "task": {"duration": 0.3, "eval_window": 0.1},
    "sim": {"dt": 5e-4, "policy": "uniform"},
    "evaluator": {"adaptive_batch": False},
}


@pytest.fixture
def programs(tmp_path, monkeypatch):
    """The program cache in a folder of its own, and a jaxuw "source" no run has seen before: the
    evaluator's programs get a name of their own per source digest, so JAX's persistent cache cannot
    serve them and the first evaluator compiles afresh (only fresh programs are stored); and no
    program in memory yet."""
    from collections import OrderedDict

    digest = os.urandom(32).hex()
    monkeypatch.setattr(compile_cache, "_PROGRAMS", str(tmp_path / "programs"))
    monkeypatch.setattr(compile_cache, "_MEMORY", OrderedDict())
    monkeypatch.setattr(compile_cache, "source_digest", lambda: digest)
    return tmp_path / "programs"


@pytest.mark.slow
def test_second_evaluator_loads_the_program_with_the_same_bits(programs):
    cfg = from_dict(SHORT)
    first = PopulationEvaluator(cfg, 4)
    assert (first.n_traces, first.n_loaded) == (1, 0)
    (entry,) = list(programs.iterdir())
    compile_cache.forget()  # as a new process: from the file
    second = PopulationEvaluator(cfg, 4)
    assert (second.n_traces, second.n_loaded) == (0, 1)
    gains = GA.genes_to_gains(GENES, cfg.ga)
    a, b = first(gains), second(gains)
    for k in a:
        assert np.array_equal(a[k], b[k]), k  # the same program: the same bits
    # in the same process the program comes from memory: the file is not read again
    entry.unlink()
    third = PopulationEvaluator(cfg, 4)
    assert (third.n_traces, third.n_loaded) == (0, 1) and third._compiled[4] is second._compiled[4]
    # anything the program is built from is in the key: another controller setting misses
    other = from_dict({**SHORT, "controller": {"mc_offset": 2.5}})
    third = PopulationEvaluator(other, 4)
    assert (third.n_traces, third.n_loaded) == (1, 0)


@pytest.mark.slow
def test_a_broken_entry_is_rebuilt_and_a_failed_write_is_not_an_error(programs, monkeypatch):
    cfg = from_dict(SHORT)
    PopulationEvaluator(cfg, 4)
    (entry,) = list(programs.iterdir())
    entry.write_bytes(b"not a program")
    compile_cache.forget()  # as a new process: from the file
    again = PopulationEvaluator(cfg, 4)
    assert (again.n_traces, again.n_loaded) == (1, 0)  # dropped, built again
    assert not entry.exists()  # (JAX's cache served the rebuild, so it is not stored again)
    assert again(GA.genes_to_gains(GENES[:1], cfg.ga))["fitness"].shape == (1,)
    monkeypatch.setattr(compile_cache, "_PROGRAMS", "/proc/no-such-folder/programs")  # cannot be written
    digest = os.urandom(32).hex()
    monkeypatch.setattr(compile_cache, "source_digest", lambda: digest)  # a fresh compilation: it tries
    ev = PopulationEvaluator(cfg, 4)
    assert ev.n_traces == 1 and np.isfinite(ev(GA.genes_to_gains(GENES[:1], cfg.ga))["fitness"]).all()


def test_only_fresh_compilations_are_stored():
    """An executable that JAX's persistent cache supplied does not serialize whole (jaxlib 0.10.2),
    so :func:`compile_fresh` reports it and the evaluator does not store it."""
    tag = os.urandom(8).hex()  # a module name no earlier run has compiled

    def f(x):
        return x * 2.0 + 1.0

    f.__name__ = f.__qualname__ = f"program_cache_probe_{tag}"
    x = np.arange(3.0)
    _, fresh = compile_cache.compile_fresh(jax.jit(f).lower(x))
    assert fresh
    _, fresh = compile_cache.compile_fresh(jax.jit(f).lower(x))
    assert fresh  # JAX's in-memory cache: the same fresh executable
    jax.clear_caches()
    assert jax.config.jax_compilation_cache_dir  # the suite's persistent cache (conftest) serves it now
    _, fresh = compile_cache.compile_fresh(jax.jit(f).lower(x))
    assert not fresh


def test_key_covers_sources_and_parts():
    k = compile_cache.program_key("a", 1)
    assert k == compile_cache.program_key("a", 1) and k != compile_cache.program_key("a", 2)
    assert len(compile_cache.source_digest()) == 64
    assert compile_cache.programs_dir() is not None  # conftest enables both caches, as the CLI does


def test_a_program_with_a_custom_call_is_never_stored(programs):
    """A LAPACK solve lowers to a custom call whose handler a loading process never sets up: such a
    program, loaded and called in a fresh process, crashed it (segmentation fault, jaxlib 0.10.2)."""
    tag = os.urandom(8).hex()

    def solve(a, b):
        return jax.numpy.linalg.solve(a, b)

    solve.__name__ = solve.__qualname__ = f"program_cache_solve_{tag}"
    a, b = np.eye(3) * 2.0, np.ones(3)
    compiled, fresh = compile_cache.compile_fresh(jax.jit(solve).lower(a, b))
    assert fresh and compile_cache.has_custom_calls(compiled)
    assert not compile_cache.store_program("k" * 64, compiled) and not programs.exists()
    plain, _ = compile_cache.compile_fresh(jax.jit(lambda x: x * 2.0).lower(b))
    assert not compile_cache.has_custom_calls(plain)


@pytest.mark.slow
def test_a_fresh_process_runs_the_waypoint_program_it_loads(tmp_path):
    """The regression of the crash above: `jaxuw tune` on the waypoint example twice with one new
    cache folder; the second process loads the first one's program and runs it."""
    args = [
        "tune",
        "--config",
        os.path.join(ROOT, "examples", "waypoints.toml"),
        "--duration",
        "0.4",
        "--set",
        "task.eval_window=0.2",
        "--population",
        "2",
        "--generations",
        "1",
        "--set",
        "ga.tournament=2",
        "--set",
        "evaluator.adaptive_batch=false",
        "--dt",
        "5e-4",
        "--set",
        "sim.policy=uniform",
        "--no-progress",
    ]
    env = {"JAXUW_CACHE_DIR": str(tmp_path / "cache")}
    timings = []
    for i in range(2):
        r = run_cli([*args, "--out", str(tmp_path / f"run{i}")], env=env)
        assert r.returncode == 0, (r.returncode, r.stderr)
        timings.append(json.loads((tmp_path / f"run{i}" / "timing.json").read_text()))
    assert [(t["programs_compiled"], t["programs_loaded"]) for t in timings] == [(1, 0), (0, 1)]
    best = [json.loads((tmp_path / f"run{i}" / "best.json").read_text()) for i in range(2)]
    assert best[0] == best[1]


@pytest.mark.slow
def test_a_damaged_entry_fails_its_checksum_and_is_never_unpickled(programs, monkeypatch, capsys):
    cfg = from_dict(SHORT)
    PopulationEvaluator(cfg, 4)
    (entry,) = list(programs.iterdir())
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte in the middle
    entry.write_bytes(bytes(data))
    unpickled = []
    real = compile_cache.pickle.loads
    monkeypatch.setattr(compile_cache.pickle, "loads", lambda b: unpickled.append(1) or real(b))
    compile_cache.forget()  # as a new process: from the file
    again = PopulationEvaluator(cfg, 4)
    assert (again.n_traces, again.n_loaded) == (1, 0) and not entry.exists() and not unpickled
    assert "failed its checksum" in capsys.readouterr().err
    assert again(GA.genes_to_gains(GENES[:1], cfg.ga))["fitness"].shape == (1,)


def test_the_least_recently_used_entries_go_first(tmp_path):
    root = tmp_path / "cache"
    (root / "programs").mkdir(parents=True)
    for i in range(5):
        f = root / "programs" / f"{i}.pkl"
        f.write_bytes(b"x" * 1000)
        os.utime(f, (1000 + i, 1000 + i))
    assert compile_cache.evict(str(root), limit=2500) == 3
    assert sorted(p.name for p in (root / "programs").iterdir()) == ["3.pkl", "4.pkl"]
    info = compile_cache.info(str(root))
    assert (info["programs"], info["bytes"]) == (2, 2000)


@pytest.mark.slow
def test_the_size_limit_comes_from_the_config_the_environment_or_the_default(monkeypatch):
    monkeypatch.delenv(compile_cache.MAX_MB_ENV, raising=False)
    monkeypatch.setattr(compile_cache, "_LIMIT_MB", None)
    assert compile_cache.limit_bytes() == 2048 * 2**20
    monkeypatch.setenv(compile_cache.MAX_MB_ENV, "64")
    assert compile_cache.limit_bytes() == 64 * 2**20
    compile_cache.set_limit(8)
    assert compile_cache.limit_bytes() == 8 * 2**20
    PopulationEvaluator(from_dict({**SHORT, "evaluator": {"cache_max_mb": 16}}), 4)
    assert compile_cache.limit_bytes() == 16 * 2**20


@pytest.fixture
def restore_cache():
    """enable() points JAX's global cache setting at its folder: put the suite's back afterwards."""
    before = (compile_cache._PROGRAMS, jax.config.jax_compilation_cache_dir)
    yield
    compile_cache._PROGRAMS = before[0]
    jax.config.update("jax_compilation_cache_dir", before[1])


def test_the_cache_is_private_and_a_folder_others_can_write_is_skipped(tmp_path, capsys, restore_cache):
    mine = tmp_path / "mine"
    assert compile_cache.enable(str(mine)) == str(mine)
    assert os.stat(mine).st_mode & 0o777 == 0o700 and os.stat(mine / "programs").st_mode & 0o777 == 0o700
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    assert compile_cache.enable(str(shared)) is None
    err = capsys.readouterr().err
    assert str(shared) in err and "writable by others" in err and len(err.strip().splitlines()) == 1


def test_writers_racing_on_one_entry_leave_a_sound_one(programs):
    import threading

    import jax.numpy as jnp

    scale = float(np.random.default_rng().uniform(1, 2))  # a program JAX's own cache has never seen
    compiled = jax.jit(lambda x: x * scale + 1.0).lower(jnp.ones(3)).compile()
    threads = [
        threading.Thread(target=compile_cache.store_program, args=("race", compiled)) for _ in range(8)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [p.name for p in programs.iterdir()] == ["race.pkl"]
    loaded = compile_cache.load_program("race", jax.devices()[:1])
    assert np.allclose(np.asarray(loaded(jnp.ones(3))), scale + 1.0)


@pytest.mark.slow
def test_cli_cache_info_and_clear(tmp_path, monkeypatch):
    """A CLI process fills its own cache folder; `jaxuw cache info` and `clear` (in this process, on
    the same folder: their process test is test_faults.py's) count it and empty it."""
    env = {"JAXUW_CACHE_DIR": str(tmp_path / "cache")}
    assert (
        run_cli(["simulate", "--duration", "0.3", "--set", "task.eval_window=0.1"], env=env).returncode == 0
    )
    monkeypatch.setenv("JAXUW_CACHE_DIR", env["JAXUW_CACHE_DIR"])
    r = cli(["cache", "info"])
    assert r.returncode == 0 and str(tmp_path / "cache") in r.stdout and "jax entries" in r.stdout, r.stderr
    assert "jax entries  0 " not in r.stdout
    r = cli(["cache", "clear"])
    assert r.returncode == 0 and "cleared" in r.stdout
    r = cli(["cache", "info"])
    assert "programs     0 " in r.stdout and "jax entries  0 " in r.stdout
