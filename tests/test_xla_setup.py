"""``jaxuw.run.xla_setup.configure``: the XLA options the CLI gives its own process, before JAX starts."""

import os
import subprocess
import sys

import pytest

from jaxuw.run import xla_setup

CODE = ("import os; from jaxuw.run import xla_setup; xla_setup.configure(3)\n"
        "import jax; from jaxuw.sim import kernel\n"
        "print(repr(os.environ.get('XLA_FLAGS', '')), len(jax.devices()), kernel.loops_are_one_kernel())\n")


def _fresh(env_update):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
    env.update(env_update)
    r = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize("env,flags,devices,one_kernel", [
    ({}, f"'--xla_backend_extra_options={xla_setup.LOOP_KERNEL_OPTION}={xla_setup.LOOP_KERNEL_BYTES}'", 3, True),
    ({"JAXUW_LOOP_KERNEL": "0"}, "''", 3, False),
    ({"XLA_FLAGS": "--xla_backend_extra_options=foo=1"}, "'--xla_backend_extra_options=foo=1'", 3, False),
    ({"JAXUW_LOOP_KERNEL": "off"}, "''", 3, False),
    ({"XLA_FLAGS": f"--xla_backend_extra_options={xla_setup.LOOP_KERNEL_OPTION}=1000"},  # too small to count
     f"'--xla_backend_extra_options={xla_setup.LOOP_KERNEL_OPTION}=1000'", 3, False),
    ({"XLA_FLAGS": "--xla_force_host_platform_device_count=1"},
     f"'--xla_force_host_platform_device_count=1 --xla_backend_extra_options={xla_setup.LOOP_KERNEL_OPTION}="
     f"{xla_setup.LOOP_KERNEL_BYTES}'", 1, True),
])
def test_configure(env, flags, devices, one_kernel):
    """Default: one device per requested core and one kernel per loop; ``JAXUW_LOOP_KERNEL=0`` turns
    the second off; a user's own ``--xla_backend_extra_options`` and device count are kept."""
    assert _fresh(env) == f"{flags} {devices} {one_kernel}"


def test_configure_after_jax_started_changes_nothing():
    """Once JAX's backend runs, XLA no longer reads XLA_FLAGS: configure() leaves flags and devices."""
    code = ("import os, jax; n = len(jax.devices())\n"
            "from jaxuw.run import xla_setup; xla_setup.configure(3)\n"
            "print(repr(os.environ.get('XLA_FLAGS', '')), n, len(jax.devices()))\n")
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXUW_LOOP_KERNEL")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "'' 1 1"
