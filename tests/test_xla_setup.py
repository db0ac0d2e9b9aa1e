"""``jaxuw.run.xla_setup.configure``: the XLA options the CLI gives its own process, before JAX starts."""

import os
import subprocess
import sys

import pytest

from jaxuw.run import xla_setup

CODE = (
    "import os, sys; from jaxuw.run import xla_setup\n"
    "if len(sys.argv) > 1: xla_setup.cpu_has_avx512 = lambda: sys.argv[1] == 'avx512'  # another CPU\n"
    "xla_setup.configure(3)\n"
    "import jax; from jaxuw.run.xla_setup import loops_are_one_kernel\n"
    "print(repr(os.environ.get('XLA_FLAGS', '')), len(jax.devices()), loops_are_one_kernel())\n"
)


def _fresh(env_update, cpu=None):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
    env.update(env_update)
    r = subprocess.run(
        [sys.executable, "-c", CODE, *([cpu] if cpu else [])],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()[-1]


LOOP = f"--xla_backend_extra_options={xla_setup.LOOP_KERNEL_OPTION}={xla_setup.LOOP_KERNEL_BYTES}"
WIDE = " --xla_cpu_prefer_vector_width=512" if xla_setup.cpu_has_avx512() else ""  # this machine's CPU
EMIT = " --xla_cpu_use_fusion_emitters=false" if xla_setup.knows_fusion_emitter_flag() else ""  # its jaxlib


@pytest.mark.slow  # a fresh process each
@pytest.mark.parametrize(
    "env,flags,devices,one_kernel",
    [
        ({}, f"'{LOOP}{WIDE}{EMIT}'", 3, True),
        ({"JAXUW_LOOP_KERNEL": "0"}, f"'{(WIDE + EMIT).strip()}'", 3, False),
        (
            {"XLA_FLAGS": "--xla_backend_extra_options=foo=1"},
            f"'--xla_backend_extra_options=foo=1{WIDE}{EMIT}'",
            3,
            False,
        ),
        ({"JAXUW_LOOP_KERNEL": "off"}, f"'{(WIDE + EMIT).strip()}'", 3, False),
        (
            {
                "XLA_FLAGS": f"--xla_backend_extra_options={xla_setup.LOOP_KERNEL_OPTION}=1000"
            },  # too small to count
            f"'--xla_backend_extra_options={xla_setup.LOOP_KERNEL_OPTION}=1000{WIDE}{EMIT}'",
            3,
            False,
        ),
        (
            {"XLA_FLAGS": "--xla_force_host_platform_device_count=1"},
            f"'--xla_force_host_platform_device_count=1 {LOOP}{WIDE}{EMIT}'",
            1,
            True,
        ),
        (
            {"XLA_FLAGS": "--xla_cpu_prefer_vector_width=256"},
            f"'--xla_cpu_prefer_vector_width=256 {LOOP}{EMIT}'",
            3,
            True,
        ),
        pytest.param(
            {"XLA_FLAGS": "--xla_cpu_use_fusion_emitters=true"},
            f"'--xla_cpu_use_fusion_emitters=true {LOOP}{WIDE}'",
            3,
            True,
            marks=pytest.mark.skipif(
                not xla_setup.knows_fusion_emitter_flag(), reason="this jaxlib's XLA does not know the flag"
            ),
        ),
    ],
)
def test_configure(env, flags, devices, one_kernel):
    """Default: one device per requested core, one kernel per loop, on an AVX-512 CPU 512-bit vectors
    and on a known jaxlib the elemental fusion emitter; ``JAXUW_LOOP_KERNEL=0`` turns the second off;
    a user's own ``--xla_backend_extra_options``, vector width, fusion emitter and device count are
    kept."""
    assert _fresh(env) == f"{flags} {devices} {one_kernel}"


@pytest.mark.slow  # a fresh process each
@pytest.mark.parametrize("cpu,wide", [("avx512", True), ("avx2", False)])
def test_vector_width_follows_the_cpu(cpu, wide):
    """Whatever this machine's CPU: 512-bit vectors are added on an AVX-512 CPU and only there."""
    want = f"'{LOOP}{' --xla_cpu_prefer_vector_width=512' if wide else ''}{EMIT}' 3 True"
    assert _fresh({}, cpu) == want


def test_the_fusion_emitter_flag_is_set_only_for_a_jaxlib_that_knows_it():
    """XLA aborts on an unknown flag: only the listed (major, minor) versions get it."""
    assert xla_setup.knows_fusion_emitter_flag("0.10.2")
    assert xla_setup.knows_fusion_emitter_flag("0.10.0.dev20261201")
    assert not xla_setup.knows_fusion_emitter_flag("0.11.0")
    assert not xla_setup.knows_fusion_emitter_flag("0.9.7")
    assert not xla_setup.knows_fusion_emitter_flag("nightly")


def test_cpu_has_avx512_reads_the_flags_line(tmp_path):
    """True only for an ``avx512f`` word on a ``flags`` line; False for a missing file."""
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512f avx512dq\n")
    assert xla_setup.cpu_has_avx512(str(info))
    info.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512_bf16x\nbugs\t: avx512f\n")
    assert not xla_setup.cpu_has_avx512(str(info))
    assert not xla_setup.cpu_has_avx512(str(tmp_path / "missing"))


@pytest.mark.slow  # a fresh process each
def test_configure_after_jax_started_changes_nothing():
    """Once JAX's backend runs, XLA no longer reads XLA_FLAGS: configure() leaves flags and devices."""
    code = (
        "import os, jax; n = len(jax.devices())\n"
        "from jaxuw.run import xla_setup; xla_setup.configure(3)\n"
        "print(repr(os.environ.get('XLA_FLAGS', '')), n, len(jax.devices()))\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "'' 1 1"
