"""Run directories that cannot be silently wrong (jaxuw.run.manifest): the manifest, the previous
checkpoint kept, the fallback resume, ``jaxuw check``, and a seeded fuzz of stopped run directories."""

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from jaxuw.config import ConfigError
from jaxuw.opt import tuners
from jaxuw.run import manifest

from .conftest import SMALL_ARGS, cli, run_cli, small_config
from .test_tune import read_history

pytestmark = pytest.mark.slow  # GA runs and the 60-case corruption fuzz


def _cfg(**ga):
    """The canonical problem of ``shared_runs`` (seed 0) as a Config."""
    return small_config(**{"seed": 0, **ga})


@pytest.fixture(scope="module")
def runs(shared_runs, tmp_path_factory):
    """(the uninterrupted canonical run's directory, the same run stopped after 2 of 5 generations,
    another seed's stopped directory to swap files from)."""
    other = tmp_path_factory.mktemp("runs") / "other"
    r = cli(["tune", *SMALL_ARGS, "--seed", "4", "--out", str(other), "--stop-after", "2"])
    assert r.returncode == 0, r.stderr
    return Path(shared_runs.finished), Path(shared_runs.stopped), other


def _snapshot(d):
    return {n: (d / n).read_bytes() for n in sorted(os.listdir(d))}


def _same_result(d, whole):
    assert read_history(d / "history.csv") == read_history(whole / "history.csv")
    assert json.loads((d / "best.json").read_text()) == json.loads((whole / "best.json").read_text())
    pa, pb = np.load(d / "population.npz"), np.load(whole / "population.npz")
    assert np.array_equal(pa["chromosomes"], pb["chromosomes"]) and np.array_equal(
        pa["fitness"], pb["fitness"]
    )


def test_the_current_checkpoint_stays_until_the_next_replaces_it(tmp_path, monkeypatch):
    """The previous checkpoint is a hard link to the current one, so a run stopped at any moment has a
    checkpoint.npz; without hard links the current one is renamed (the previous one is then the newest)."""
    import errno

    from jaxuw.run.io import atomic_write_bytes
    from jaxuw.run.manifest import rotate_checkpoint

    ck, prev = tmp_path / "checkpoint.npz", tmp_path / "checkpoint.prev.npz"
    ck.write_bytes(b"one")
    rotate_checkpoint(str(tmp_path))
    assert ck.read_bytes() == prev.read_bytes() == b"one" and os.path.samefile(ck, prev)
    atomic_write_bytes(str(ck), b"two")
    assert ck.read_bytes() == b"two" and prev.read_bytes() == b"one"

    def no_links(src, dst):
        raise OSError(errno.EPERM, "no hard links here")

    monkeypatch.setattr(os, "link", no_links)
    rotate_checkpoint(str(tmp_path))
    assert not ck.exists() and prev.read_bytes() == b"two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.prev.npz"]


def test_a_run_directory_has_a_manifest_and_keeps_the_previous_checkpoint(runs):
    whole, stopped, _ = runs
    files = json.loads((stopped / "manifest.json").read_text())["files"]
    assert {
        "config.toml",
        "checkpoint.npz",
        "checkpoint.prev.npz",
        "history.csv",
        "best.json",
        "population.npz",
    } <= set(files)
    for name, entry in files.items():
        assert manifest.digest(str(stopped / name)) == entry["sha256"]
    with np.load(stopped / "checkpoint.npz") as a, np.load(stopped / "checkpoint.prev.npz") as b:
        assert len(a["populations"]) == 2 and len(b["populations"]) == 1
    v = manifest.inspect(str(stopped))
    assert v.checkpoint == "checkpoint.npz" and v.iterations == 2 and not v.warning


def test_the_zeroed_checkpoint_resumes_from_the_previous_one(tmp_path, runs):
    """64 bytes zeroed in the middle of checkpoint.npz: the CLI continues from the previous checkpoint
    with one warning line, and the finished run equals the uninterrupted one."""
    whole, stopped, _ = runs
    d = tmp_path / "run"
    shutil.copytree(stopped, d)
    data = bytearray((d / "checkpoint.npz").read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = bytes(64)
    (d / "checkpoint.npz").write_bytes(bytes(data))
    r = run_cli(["check", str(d)])
    assert r.returncode == 2 and "checkpoint.npz" in r.stdout and "previous checkpoint" in r.stdout, r.stdout
    r = cli(["tune", "--resume", str(d), "--no-progress"])
    assert r.returncode == 0, r.stderr
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "continuing from the previous checkpoint" in warnings[0], r.stderr
    assert "Traceback" not in r.stderr
    _same_result(d, whole)
    assert (d / "checkpoint.npz.damaged").exists()
    r = cli(["check", str(d)])
    assert r.returncode == 0 and "complete: 5 of 5 generations" in r.stdout, r.stdout


def test_check_reports_a_sound_directory_and_refuses_a_broken_one(tmp_path, runs):
    _, stopped, _ = runs
    r = cli(["check", str(stopped)])
    assert r.returncode == 0 and "config.toml" in r.stdout and "verified" in r.stdout, (r.stdout, r.stderr)
    d = tmp_path / "run"
    shutil.copytree(stopped, d)
    text = (d / "config.toml").read_text()
    changed = re.sub(r"(\[ga\][^\[]*\nseed = )0\n", r"\g<1>5\n", text)  # ga.seed
    assert changed != text
    (d / "config.toml").write_text(changed)
    before = _snapshot(d)
    r = cli(["tune", "--resume", str(d), "--no-progress"])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "config.toml" in r.stderr, (
        r.stderr
    )
    assert _snapshot(d) == before
    r = cli(["check", str(d)])
    assert r.returncode == 2 and "not resumable" in r.stdout


def _corrupt(d, other, rng):
    names = [n for n in manifest.KEPT + (manifest.MANIFEST,) if (d / n).exists()]
    name = names[rng.integers(len(names))]
    how = ["flip", "truncate", "delete", "swap"][rng.integers(4)]
    path = d / name
    if how == "flip":
        data = bytearray(path.read_bytes())
        for _ in range(rng.integers(1, 4)):
            i = rng.integers(len(data))
            data[i] ^= 1 << rng.integers(8)
        path.write_bytes(bytes(data))
    elif how == "truncate":
        data = path.read_bytes()
        path.write_bytes(data[: rng.integers(len(data))])
    elif how == "delete":
        path.unlink()
    elif (other / name).exists():
        shutil.copyfile(other / name, path)
    else:
        path.unlink()
        how = "delete"
    return name, how


def test_fuzzed_run_directories_fail_cleanly_or_resume_to_the_same_result(tmp_path, runs):
    """60 seeded corruptions of a stopped run (a byte flip, a truncation, a deletion or another run's
    file, for each kept file): each either stops with one line and leaves the directory as it was, or
    resumes to the uninterrupted run's result. Never a traceback, never another result."""
    whole, stopped, other = runs
    rng = np.random.default_rng(2026)
    outcomes = {"refused": 0, "resumed": 0}
    for i in range(60):
        d = tmp_path / f"case{i}"
        shutil.copytree(stopped, d)
        name, how = _corrupt(d, other, rng)
        before = _snapshot(d)
        try:
            tuners.run(_cfg(), "ga", out=str(d), resume=True)
        except ConfigError as exc:
            assert "\n" not in str(exc), (name, how, str(exc))
            assert _snapshot(d) == before, (name, how, str(exc))
            outcomes["refused"] += 1
        else:
            _same_result(d, whole)
            outcomes["resumed"] += 1
        shutil.rmtree(d)
    assert outcomes["refused"] > 0 and outcomes["resumed"] > 0, outcomes


def test_a_ga_checkpoint_with_the_generator_as_json_loads_to_the_state_it_held(shared_runs, tmp_path):
    """A GA checkpoint that holds the generator as JSON (``rng_state``) instead of the strategy's state
    arrays (``state_*``, as jaxuw 0.1 wrote them) loads to the same GAState: the generator, the
    generation count, the last population and its fitness, and the elite, rebuilt by telling the
    logged generations again."""
    from jaxuw.opt import strategy_for
    from jaxuw.opt.record import Run
    from jaxuw.opt.state import rng_from
    from tests.conftest import small_config

    cfg = small_config()
    ck = os.path.join(shared_runs.stopped, "checkpoint.npz")
    strategy = strategy_for("ga", cfg)
    now = Run.load(ck, strategy, cfg)
    with np.load(ck) as z:  # the entries jaxuw 0.1 wrote (no method, no state arrays)
        kept = ("populations", "n_evaluated", "wall_s", "config", "scenarios")
        old = {k: z[k] for k in z.files if k in kept or k.startswith("metric_")}
    old["rng_state"] = np.asarray(json.dumps(rng_from(now.state.rng).bit_generator.state))
    np.savez(tmp_path / "old.npz", **old)
    then = Run.load(str(tmp_path / "old.npz"), strategy, cfg)
    assert int(then.state.generation) == 2 == len(then.candidates)
    for a, b in zip(then.state, now.state):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.slow
def test_a_run_stopped_before_its_first_checkpoint_resumes_from_the_start(tmp_path):
    """A run stopped while its first generation compiles leaves config.toml and the manifest that
    vouches for it: ``--resume`` (and ``check``) take it as a run to restart, not as results to keep,
    and the run equals an uninterrupted one."""
    from jaxuw.run.rundir import open_run_dir

    out = tmp_path / "cut"
    open_run_dir(str(out), small_config()).release()
    assert sorted(os.listdir(out)) == ["config.toml", "manifest.json"]
    assert cli(["check", str(out)]).returncode == 0
    r = cli(["tune", "--resume", str(out), "--no-progress"])
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "ref"
    assert cli(["tune", *SMALL_ARGS, "--out", str(ref)]).returncode == 0
    assert json.loads((out / "best.json").read_text()) == json.loads((ref / "best.json").read_text())
    assert read_history(out / "history.csv") == read_history(ref / "history.csv")
