"""Where gradients through the rollout stop being useful: the surrogate's gradient vs the horizon.

    python scripts/gradient_horizon.py                      # horizons 1, 2, 5, 10, 20, 60 s
    python scripts/gradient_horizon.py --horizons 1 5 20 60 --json docs/gradient_horizon.json

For the paper-GA gains and one random chromosome, at each horizon (fitness window = the last half,
at most 10 s): the reverse-mode gradient of log F̃ (jaxuw.sim.gradient) with respect to log-gains,
whether it is finite, its norm, and its agreement with central finite differences at two step
sizes (1e-3 and 1e-4 in log-gain): when the loss is smooth the three agree; when the rollout is
long enough for the surrogate to become rough, they do not — the gradient is then exact for the
discrete rollout but useless for optimisation. Also the wall time of one value-and-gradient.
"""

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxuw
from jaxuw.config import from_dict
from jaxuw.sim.gradient import rollout_surrogate
from jaxuw.sim.simulate import as_arrays


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--horizons", type=float, nargs="+", default=[1, 2, 5, 10, 20, 60])
    ap.add_argument("--json")
    args = ap.parse_args()
    sets = {
        "paper-GA": jaxuw.PAPER_GA,
        "random": jaxuw.Gains(K1=120.0, K2=37.0, psi=250.0, gamma=(0.3, 0.7), mu=90.0, B=300.0),
    }
    rows = []
    with jax.enable_x64(True):
        for T in args.horizons:
            cfg = from_dict({"task": {"duration": float(T), "eval_window": float(min(T / 2, 10.0))}})
            plant, task = as_arrays(cfg.plant, jnp.float64), as_arrays(cfg.task, jnp.float64)
            for name, g in sets.items():
                x0 = jnp.log(jnp.asarray([g.K1, g.K2, g.psi, *g.gamma, g.mu, g.B], jnp.float64))

                def loss(x):
                    v = jnp.exp(x)
                    gains = jaxuw.Gains(v[0], v[1], v[2], v[3:5], v[5], v[6])
                    return rollout_surrogate(gains, plant, task, cfg.controller, cfg.sim)[0]

                vg = jax.jit(jax.value_and_grad(loss))
                val, grad = vg(x0)
                jax.block_until_ready(grad)
                t0 = time.perf_counter()
                val, grad = vg(x0)
                jax.block_until_ready(grad)
                wall = time.perf_counter() - t0
                f = jax.jit(loss)
                fd = {}
                for h in (1e-3, 1e-4):
                    fd[h] = np.array([(f(x0.at[i].add(h)) - f(x0.at[i].add(-h))) / (2 * h) for i in range(7)])
                grad = np.asarray(grad)
                mis = {
                    h: float(np.linalg.norm(grad - d) / max(np.linalg.norm(grad), 1e-300))
                    for h, d in fd.items()
                }
                rows.append(
                    {
                        "horizon_s": T,
                        "gains": name,
                        "log_surrogate": float(val),
                        "finite": bool(np.isfinite(grad).all()),
                        "grad_norm": float(np.linalg.norm(grad)),
                        "fd_mismatch_1e-3": mis[1e-3],
                        "fd_mismatch_1e-4": mis[1e-4],
                        "value_and_grad_s": wall,
                    }
                )
                r = rows[-1]
                print(
                    f"T = {T:5g} s  {name:8s}  log F~ {r['log_surrogate']:8.3f}  |grad| {r['grad_norm']:9.3g}  "
                    f"finite {r['finite']}  FD mismatch {r['fd_mismatch_1e-3']:.2g} (h 1e-3) "
                    f"{r['fd_mismatch_1e-4']:.2g} (h 1e-4)  {wall:.1f} s",
                    flush=True,
                )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
