"""Faults a user meets: a full disk (at any write), two runs on one directory, a restart over results,
damaged files, folders that hold no run, gains outside the design conditions. Each ends in one line
(exit 2) or a warning, never a traceback, and never leaves half-written output."""

import errno
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxuw.opt.tune import tune
from jaxuw.run import io as IO
from tests.conftest import SIM_ARGS, SMALL_ARGS, cli, copy_run, run_cli, small_config
from tests.test_tune import read_history


class FailingWrites:
    """Make the ``k``-th write of this process (1-based: a file's bytes, a lock, a new folder) raise
    ``OSError(err)``; ``paths`` lists every write seen, the failed one last."""

    def __init__(self, monkeypatch, k=None, err=errno.ENOSPC):
        self.k, self.err, self.paths = k, err, []
        real_write, real_mkdir = IO._write, IO._mkdir

        def write(fh, data, path):
            self._count(path)
            return real_write(fh, data, path)

        def mkdir(path, mode):
            self._count(path)
            return real_mkdir(path, mode)

        monkeypatch.setattr(IO, "_write", write)
        monkeypatch.setattr(IO, "_mkdir", mkdir)

    def _count(self, path):
        if _in_cache(path):  # the compile cache: a failed entry only costs the next run its compilation
            return
        self.paths.append(path)
        if len(self.paths) == self.k:
            raise OSError(self.err, os.strerror(self.err), path)


def _files(root):
    return sorted(os.path.relpath(os.path.join(d, n), root) for d, _, ns in os.walk(root) for n in ns)


def _one_line(r):
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, (r.returncode, r.stderr)
    return lines[0]


def _target(path):
    """The file a write of ``path`` (an atomic write's temporary ``.NAME.XXXX.tmp``) produces."""
    name = os.path.basename(path)
    return name[1:].rsplit(".", 2)[0] if name.endswith(".tmp") else name


def _in_cache(path):
    return os.path.abspath(path).startswith(os.path.abspath(os.environ["JAXUW_CACHE_DIR"]))


@pytest.mark.slow  # runs a GA (or the shared runs)
def test_a_full_disk_at_any_write_of_a_tune_is_one_line_and_leaves_nothing_half_written(
    tmp_path, monkeypatch, shared_runs
):
    """Each write of a small `jaxuw tune` in turn (the folder, the lock, config.toml, the manifest, every
    checkpoint and derived file, timing.json) fails with ENOSPC: one line naming the file, exit 2, no
    temporary or lock left; either nothing is left at all, or a run directory that `jaxuw check`
    passes and whose resume gives the uninterrupted run."""
    whole = shared_runs.finished
    counting = FailingWrites(monkeypatch)
    assert cli(["tune", *SMALL_ARGS, "--out", str(tmp_path / "count")]).returncode == 0
    assert len(counting.paths) >= 5 * 5 + 4, (
        counting.paths
    )  # 5 per generation, folder, lock, config, manifest
    outcomes = {"nothing left": 0, "resumable": 0}
    for k in range(1, len(counting.paths) + 1):
        root = tmp_path / f"k{k}"
        root.mkdir()
        out = root / "run"
        failing = FailingWrites(monkeypatch, k)
        r = cli(["tune", *SMALL_ARGS, "--out", str(out)])
        monkeypatch.undo()
        line = _one_line(r)
        assert "No space left on device" in line and _target(failing.paths[-1]) in line, (k, line)
        left = _files(root)
        assert not [f for f in left if f.endswith(".tmp") or f.endswith(".jaxuw.lock")], (k, left)
        if not left:
            assert ("nothing was written" in line or "cannot write to" in line) and not out.exists(), line
            outcomes["nothing left"] += 1
            continue
        # a write before the last checkpoint names the resume; timing.json, written last, loses only timings
        assert f"jaxuw tune --resume {out}" in line or "only this call's timings are lost" in line, (k, line)
        assert cli(["check", str(out)]).returncode == 0, (k, line)
        assert cli(["tune", "--resume", str(out)]).returncode == 0
        assert json.loads((out / "best.json").read_text()) == json.loads(open(f"{whole}/best.json").read())
        assert read_history(out / "history.csv") == read_history(f"{whole}/history.csv")
        outcomes["resumable"] += 1
    assert outcomes["nothing left"] >= 3 and outcomes["resumable"] >= 20, outcomes


@pytest.mark.parametrize("err", [errno.EDQUOT, errno.EROFS, errno.EACCES])
def test_a_quota_a_read_only_or_a_forbidden_folder_is_one_line_too(tmp_path, monkeypatch, err):
    for k in (1, 4):  # the run directory itself; its first manifest
        out = tmp_path / f"{err}-{k}"
        FailingWrites(monkeypatch, k, err)
        r = cli(["tune", *SMALL_ARGS, "--out", str(out)])
        monkeypatch.undo()
        line = _one_line(r)
        assert os.strerror(err) in line and out.name in line and not out.exists(), line


@pytest.mark.slow  # runs a GA (or the shared runs)
def test_a_full_disk_in_simulate_and_plot_removes_what_the_command_wrote(tmp_path, monkeypatch, shared_runs):
    """`simulate --out` (its folder, trace.npz, metrics.json) and `plot` (the figures folder and every
    figure) at each write in turn: one line, exit 2, and the folder as it was before the command."""
    args = ["simulate", *SIM_ARGS, "--out"]
    counting = FailingWrites(monkeypatch)
    assert cli([*args, str(tmp_path / "count" / "out")]).returncode == 0
    n = len(counting.paths)
    monkeypatch.undo()
    assert n >= 3
    for k in range(1, n + 1):
        FailingWrites(monkeypatch, k)
        r = cli([*args, str(tmp_path / f"sim{k}" / "out")])
        monkeypatch.undo()
        line = _one_line(r)
        target = _target(counting.paths[k - 1].replace(str(tmp_path / "count"), str(tmp_path / f"sim{k}")))
        assert "No space left on device" in line and target in line, (k, line)
        assert not (tmp_path / f"sim{k}").exists(), k
    run = copy_run(shared_runs.finished, tmp_path / "run")
    before = _files(run)
    counting = FailingWrites(monkeypatch)
    assert cli(["plot", run]).returncode == 0
    n = len(counting.paths)
    monkeypatch.undo()
    shutil.rmtree(os.path.join(run, "figures"))
    assert n >= 9  # the figures folder and four figures as PNG and PDF
    for k in (1, 2, n // 2, n):
        FailingWrites(monkeypatch, k)
        r = cli(["plot", run])
        monkeypatch.undo()
        assert "No space left on device" in _one_line(r) and _files(run) == before, k


@pytest.mark.slow  # runs a GA (or the shared runs)
def test_a_full_disk_at_the_third_checkpoint_resumes_to_the_uninterrupted_result(tmp_path, monkeypatch):
    out = tmp_path / "run"
    calls = []
    real = IO._write

    def full(fh, data, path):
        calls.extend([path] if os.path.basename(path).startswith(".checkpoint.npz") else [])
        if len(calls) > 2:  # the third checkpoint finds the disk full
            raise OSError(errno.ENOSPC, "No space left on device", path)
        return real(fh, data, path)

    monkeypatch.setattr(IO, "_write", full)
    r = cli(["tune", *SMALL_ARGS, "--out", str(out)])
    monkeypatch.undo()
    line = _one_line(r)
    assert "No space left on device" in line and "checkpoint.npz holds 2 of 5 generations" in line
    assert f"jaxuw tune --resume {out}" in line
    assert not any(n.endswith(".tmp") or n == ".jaxuw.lock" for n in os.listdir(out))
    r = cli(["tune", "--resume", str(out)])
    assert r.returncode == 0, r.stderr
    ref = tune(small_config(seed=0))
    best = json.loads((out / "best.json").read_text())
    assert best["chromosome"] == ref.best_chromosome and best["fitness"] == ref.best_fitness
    assert np.array_equal(np.load(out / "population.npz")["chromosomes"], ref.populations)


@pytest.mark.slow  # runs a GA (or the shared runs)
def test_a_failed_command_keeps_the_program_it_stored_in_the_compile_cache(tmp_path, monkeypatch):
    """The first checkpoint of a tune that compiled its program afresh finds the disk full: the command
    removes what it created in its run directory, but not the compile cache's entry, which the next
    run loads instead of tracing again (JAX's own cache would serve the compilation, and a program
    JAX served is never stored, so a removed entry would stay missing)."""
    from jaxuw.run import compile_cache

    programs = tmp_path / "programs"
    monkeypatch.setattr(compile_cache, "_PROGRAMS", str(programs))
    monkeypatch.setattr(compile_cache, "enable", lambda path=None: str(tmp_path))  # the CLI keeps it
    digest = os.urandom(32).hex()  # a source no run has compiled: a fresh compilation, stored
    monkeypatch.setattr(compile_cache, "source_digest", lambda: digest)
    real = IO._write

    def full(fh, data, path):
        if os.path.basename(path).startswith(".checkpoint.npz"):
            raise OSError(errno.ENOSPC, "No space left on device", path)
        return real(fh, data, path)

    monkeypatch.setattr(IO, "_write", full)
    r = cli(["tune", *SMALL_ARGS, "--out", str(tmp_path / "run")])
    assert "No space left on device" in _one_line(r) and not (tmp_path / "run").exists()
    assert len(list(programs.iterdir())) == 1
    monkeypatch.setattr(IO, "_write", real)
    compile_cache.forget()  # as the next process: from the file
    again = tune(small_config())
    assert (again.n_traces, again.n_loaded) == (0, 1)


@pytest.fixture
def small_tmpfs(tmp_path):
    """A real 300-kB tmpfs, 292 kB of it already full (root only: skipped where mounting is refused)."""
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        (mnt / "filler").write_bytes(b"\0" * 292 * 1024)
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=True)


def test_a_really_full_disk_is_one_line(small_tmpfs):
    out = small_tmpfs / "run"
    r = cli(["tune", *SMALL_ARGS, "--out", str(out)])
    line = _one_line(r)
    assert "No space left on device" in line and str(small_tmpfs) in line, line
    assert os.listdir(small_tmpfs) == ["filler"], os.listdir(small_tmpfs)
    r = cli(["simulate", *SIM_ARGS, "--out", str(out)])
    assert "No space left on device" in _one_line(r) and os.listdir(small_tmpfs) == ["filler"]


# --------------------------------------------------------------------------- check agrees with resume


@pytest.mark.parametrize("make", ["empty", "simulate output", "examples"])
def test_a_folder_that_holds_no_run_is_one_line_for_check_and_resume(tmp_path, make):
    from tests.conftest import ROOT

    d = tmp_path / "d"
    if make == "empty":
        d.mkdir()
    elif make == "simulate output":
        assert cli(["simulate", *SIM_ARGS, "--out", str(d)]).returncode == 0
    else:
        d = os.path.join(ROOT, "examples")
    before = _files(d)
    for args in (["check", str(d)], ["tune", "--resume", str(d)]):
        r = cli(args)
        assert "holds no jaxuw run" in _one_line(r) and r.stdout == "", (args, r.stdout)
    assert _files(d) == before


@pytest.mark.slow  # runs a GA (or the shared runs)
def test_check_says_a_finished_run_is_complete_and_a_resume_changes_nothing(shared_runs, tmp_path):
    run = copy_run(shared_runs.finished, tmp_path / "run")
    r = cli(["check", run])
    assert r.returncode == 0 and "complete: 5 of 5 generations" in r.stdout and "--generations N" in r.stdout
    assert "resumable" not in r.stdout, r.stdout
    r = cli(["check", shared_runs.stopped])
    assert r.returncode == 0 and "resumable: 2 iteration(s) of 5 in checkpoint.npz" in r.stdout, r.stdout
    before = {n: open(os.path.join(run, n), "rb").read() for n in os.listdir(run)}
    r = cli(["tune", "--resume", run, "--no-progress"])
    assert r.returncode == 0 and "already complete (5/5 generations)" in r.stdout
    assert "wrote" not in r.stdout, r.stdout
    assert {n: open(os.path.join(run, n), "rb").read() for n in os.listdir(run)} == before


@pytest.mark.slow  # runs a GA (or the shared runs)
def test_a_finished_run_continues_to_a_raised_budget_equal_to_an_uninterrupted_run(shared_runs, tmp_path):
    run = copy_run(shared_runs.finished, tmp_path / "run")
    r = cli(["tune", "--resume", run, "--generations", "4"])
    assert "(ga.generations): the run in" in _one_line(r) and "has done 5" in r.stderr
    assert "budget >= 5 (got 4)" in r.stderr
    r = cli(["tune", "--resume", run, "--generations", "7", "--no-progress"])
    assert r.returncode == 0, r.stderr
    ref = tune(small_config(generations=7))
    pop = np.load(os.path.join(run, "population.npz"))
    assert np.array_equal(pop["chromosomes"], ref.populations) and np.array_equal(
        pop["fitness"], ref.fitnesses
    )
    assert json.loads(open(os.path.join(run, "best.json")).read())["chromosome"] == ref.best_chromosome
    assert "generations = 7" in open(os.path.join(run, "config.toml")).read()
    r = cli(["check", run])
    assert r.returncode == 0 and "complete: 7 of 7 generations" in r.stdout, r.stdout
    stopped = copy_run(shared_runs.stopped, tmp_path / "stopped")  # a stopped run takes a new budget too
    assert cli(["tune", "--resume", stopped, "--generations", "7", "--no-progress"]).returncode == 0
    assert np.array_equal(np.load(os.path.join(stopped, "population.npz"))["chromosomes"], ref.populations)


@pytest.mark.slow  # runs a GA (or the shared runs)
@pytest.mark.filterwarnings("error::RuntimeWarning")  # CMA-ES's weights at mu = 1: no division by zero
def test_a_population_of_two_is_refused_only_by_the_method_with_a_tournament(tmp_path):
    two = ["--population", "2", "--generations", "2", *SIM_ARGS, "--no-progress"]
    r = cli(["tune", *two, "--out", str(tmp_path / "ga")])
    assert "ga.tournament: must be in [1, ga.population = 2] (got 3)" in _one_line(r)
    assert not (tmp_path / "ga").exists()
    for method in ("random", "cmaes"):
        r = cli(["tune", "--method", method, *two, "--out", str(tmp_path / method)])
        assert r.returncode == 0, r.stderr
        r = cli(["tune", "--resume", str(tmp_path / method), "--no-progress"])  # method from the checkpoint
        assert r.returncode == 0 and "already complete" in r.stdout, r.stderr


# --------------------------------------------------------------------------- locks, damaged files


@pytest.mark.slow  # a second process holds the lock
def test_a_second_run_on_a_locked_directory_exits_2_and_a_stale_lock_is_taken_over(tmp_path):
    """Two `jaxuw tune --resume DIR` at once: the second exits 2 naming the first; after the first is
    killed (kill -9: its lock stays behind, its pid is gone) a resume takes the lock over."""
    out = tmp_path / "run"
    long = [*SMALL_ARGS, "--generations", "400"]
    assert cli(["tune", *long, "--out", str(out), "--stop-after", "1"]).returncode == 0
    assert ".jaxuw.lock" not in os.listdir(out)  # released at the end of a run
    first = subprocess.Popen(
        [sys.executable, "-m", "jaxuw", "tune", "--resume", str(out), "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.time() + 120
        while not (out / ".jaxuw.lock").exists():
            assert first.poll() is None and time.time() < deadline, "the first run never took the lock"
            time.sleep(0.05)
        r = cli(["tune", "--resume", str(out), "--no-progress"])
        assert first.poll() is None, "the first run ended before the second started"
        assert r.returncode == 2 and f"in use by process {first.pid}" in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    finally:
        first.kill()
        first.communicate()
    assert (out / ".jaxuw.lock").exists()  # kill -9 leaves it behind ...
    r = cli(["tune", "--resume", str(out), "--no-progress", "--stop-after", "1"])
    assert r.returncode == 0, r.stderr  # ... and a later run takes it over
    assert ".jaxuw.lock" not in os.listdir(out)


def test_simulate_out_refuses_a_non_empty_folder_unless_forced(tmp_path):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "fig06_convergence.png").write_text("an earlier run's")
    args = ["simulate", *SIM_ARGS, "--out", str(out)]
    r = cli(args)
    assert r.returncode == 2 and "is not empty" in r.stderr and "--force" in r.stderr
    assert os.listdir(out) == ["fig06_convergence.png"]
    r = cli([*args, "--force"])
    assert r.returncode == 0, r.stderr
    assert {"metrics.json", "trace.npz"} <= set(os.listdir(out))


def test_resume_without_checkpoint_over_results_is_refused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text("[ga]\nseed = 0\n")
    (out / "best.json").write_text("{}")
    for args in (["tune", "--resume", str(out)], ["check", str(out)]):
        r = cli(args)
        assert r.returncode == 2, r.stderr
        assert "has no checkpoint.npz but holds best.json" in r.stderr + r.stdout, (r.stdout, r.stderr)
    assert sorted(os.listdir(out)) == ["best.json", "config.toml"]


def test_damaged_checkpoint_is_reported_once(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text("[ga]\nseed = 0\n")
    (out / "checkpoint.npz").write_bytes(b"not a zip file")
    r = cli(["tune", "--resume", str(out)])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "checkpoint.npz: damaged (not a checkpoint: not a zip archive)" in r.stderr, r.stderr


def test_simulate_warns_about_gains_outside_the_design_conditions():
    r = cli(["simulate", "--gains", "K1=0,K2=0.5,psi=470,gamma1=0.5,gamma2=0.05,mu=47,B=27", *SIM_ARGS])
    assert r.returncode == 0, r.stderr
    warn = [line for line in r.stderr.splitlines() if "warning" in line]
    assert len(warn) == 1 and "K1 > 0 (got 0)" in warn[0] and "K2 > 1 (got 0.5)" in warn[0]
    r = cli(["simulate", "--gains", "paper-ga", *SIM_ARGS])
    assert r.returncode == 0 and "warning" not in r.stderr


@pytest.mark.parametrize(
    "module,args,extra",
    [
        ("optax", ["tune", "--method", "gradient", "--out", "run"], "tuners"),
        ("matplotlib", ["compare", "--out", "run"], "plots"),
    ],
)
def test_a_missing_optional_dependency_names_its_extra(tmp_path, monkeypatch, module, args, extra):
    for name in [m for m in sys.modules if m == module or m.startswith(module + ".")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, module, None)  # `import module` raises ImportError
    r = cli(args, cwd=tmp_path)
    assert r.returncode == 2 and f"pip install 'jaxuw[{extra}]'" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and os.listdir(tmp_path) == []


def test_first_contact_messages():
    r = cli([])
    assert r.returncode == 2 and r.stderr.startswith("usage: jaxuw") and "name a command" in r.stderr
    r = cli(["--version"])
    assert r.returncode == 0 and r.stdout.startswith("jaxuw ")
    assert len(cli(["plot", "--help"]).stdout.split("\n\n")[1]) > 40  # a description per subcommand
    from jaxuw.cli.parser import build_parser

    for name, sub in build_parser()._subparsers._group_actions[0].choices.items():
        assert sub.description and len(sub.description) > 40, name


@pytest.mark.slow  # runs a GA (or the shared runs)
def test_the_console_entry_point_runs_each_command_in_a_process(tmp_path, shared_runs):
    """`python -m jaxuw` (the console script's code path, below sys.exit) for the commands without a
    process test of their own elsewhere: check and cache; a bad flag exits 2 from the process too."""
    r = run_cli(["check", shared_runs.finished])
    assert r.returncode == 0 and "complete: 5 of 5 generations" in r.stdout, r.stderr
    r = run_cli(["cache", "info"])
    assert r.returncode == 0 and r.stdout.startswith("location"), r.stderr
    r = run_cli(["tune", "--population", "1", "--out", str(tmp_path / "x")])
    assert r.returncode == 2 and "--population (ga.population)" in r.stderr and not (tmp_path / "x").exists()
