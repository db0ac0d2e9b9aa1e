"""The start-up time of a jaxuw process: what every ``jaxuw`` command, every notebook kernel and every
process the test suite starts pays before its first computation.

    python benchmarks/startup.py [--rounds 5] [--versus OTHER_PYTHON] [--json FILE]

Each round runs, in fresh processes, ``import ml_dtypes`` (JAX's dtype extension, imported by
``import jax``), ``import jax`` and ``python -m jaxuw --version`` (which imports the CLI, hence jaxuw
and JAX); with ``--versus`` the same three in another interpreter (a virtual environment with other
versions installed), alternating with this one, so that the machine's drift hits both alike.
Reported: the installed versions and, per command, the minimum and median wall time over the rounds.
"""

import argparse
import statistics
import subprocess
import sys
import time

import _common

COMMANDS = {
    "import ml_dtypes": ["-c", "import ml_dtypes"],
    "import jax": ["-c", "import jax"],
    "jaxuw --version": ["-m", "jaxuw", "--version"],
}
VERSIONS = "import jax, ml_dtypes, numpy; print(jax.__version__, ml_dtypes.__version__, numpy.__version__)"


def wall(python, args):
    t0 = time.perf_counter()
    subprocess.run([python, *args], check=True, capture_output=True, cwd=_common.ROOT)
    return time.perf_counter() - t0


def versions(python):
    out = subprocess.run([python, "-c", VERSIONS], check=True, capture_output=True, text=True).stdout
    return dict(zip(("jax", "ml_dtypes", "numpy"), out.split()))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--versus", help="another Python interpreter (e.g. a venv's bin/python) to run beside")
    ap.add_argument("--json")
    args = ap.parse_args()
    pythons = {"this": sys.executable, **({"versus": args.versus} if args.versus else {})}
    times = {name: {cmd: [] for cmd in COMMANDS} for name in pythons}
    for _ in range(args.rounds):
        for cmd, argv in COMMANDS.items():
            for name, python in pythons.items():
                times[name][cmd].append(wall(python, argv))
    result = {}
    for name, python in pythons.items():
        v = versions(python)
        result[name] = {"python": python, **v, "commands": {}}
        print(f"{name}: {python} (jax {v['jax']}, ml_dtypes {v['ml_dtypes']}, numpy {v['numpy']})")
        for cmd, ts in times[name].items():
            row = {"min_s": min(ts), "median_s": statistics.median(ts)}
            result[name]["commands"][cmd] = row
            print(f"  {cmd:18s} {row['min_s']:.2f} s (median {row['median_s']:.2f} s of {args.rounds})")
    _common.write_json(args.json, {"rounds": args.rounds, "interpreters": result})


if __name__ == "__main__":
    main()
