"""Cost of one XLA:CPU thunk in a ``lax.scan`` body, below and above the sequential-execution threshold.

    python benchmarks/thunk_dispatch.py [--devices 1] [--steps 20000]

XLA runs a loop body's thunks inline in the calling thread only when every buffer is <= 512 bytes
(64 float64); above that they go through the intra-op thread pool. The body here is k pairs of
(reduction, element-wise update) on four float64 vectors of n elements, so it compiles to about 3k
thunks whatever n; the time per thunk for n = 64, 65 and 128 shows what the pool costs per thunk
(benchmarks/NOTES.md, row 17). Minimum of 5 timed calls after one warm-up call.
"""

import argparse
import os
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--devices", type=int, default=1)
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={args.devices}")
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)

    def make(k):
        def body(c, _):
            xs = list(c)
            for i in range(k):
                j = i % len(xs)
                xs[j] = xs[j] * 0.999 + 1e-3 * jnp.sum(xs[j])
            return tuple(xs), None

        return jax.jit(lambda x: jax.lax.scan(body, x, None, length=args.steps)[0])

    print("| elements | bytes | pairs k | fusions | µs per step | ns per thunk |")
    print("|---|---|---|---|---|---|")
    for n in (64, 65, 128):
        for k in (20, 50):
            f = make(k)
            x = tuple(jnp.ones(n) * (0.1 + 0.01 * i) for i in range(4))
            jax.block_until_ready(f(x))
            best = min(_timed(f, x) for _ in range(5))
            fusions = f.lower(x).compile().as_text().count("fusion(")
            print(
                f"| {n} | {8 * n} | {k} | {fusions} | {best / args.steps * 1e6:.2f} | "
                f"{best / args.steps / (2 * k) * 1e9:.0f} |",
                flush=True,
            )


def _timed(f, x):
    import jax

    t = time.perf_counter()
    jax.block_until_ready(f(x))
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
