"""jaxuw against what a user would write instead, on the same equations (``tests/numpy_twin.py``):

(a) NumPy right-hand side + ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-8, atol 1e-10), one
    chromosome at a time;
(b) NumPy fixed-step RK4 vectorised over the population (same dt as jaxuw).

Each is timed per simulated second on a short horizon, side by side with jaxuw's compiled
population evaluator in the same process (compile time reported apart, not in the ratio).

    python benchmarks/baseline.py [--horizon 0.2] [--populations 1,16,256] [--json FILE]
    python benchmarks/baseline.py --populations 16 --json benchmarks/baseline.json   # the committed results
"""

import argparse
import time

import _common
import numpy as np
import scipy.integrate  # noqa: F401  (imported before timing)

import jaxuw
from jaxuw.config import from_dict
from jaxuw.opt import ga as GA
from jaxuw.sim.rollout import steps_per_rollout
from tests import numpy_twin as twin


def twin_gains(genes):
    g = GA.genes_to_gains(genes, jaxuw.GASettings())
    return {"K1": g.K1, "K2": g.K2, "psi": g.psi, "mu": g.mu, "B": g.B, "gamma": g.gamma}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--horizon", type=float, default=0.2, help="simulated seconds per measurement")
    ap.add_argument("--populations", default="1,4,16,64,256")
    ap.add_argument(
        "--devices", type=int, default=2, help="host devices (CPU cores) to shard over; default 2"
    )
    ap.add_argument(
        "--scenario-population",
        type=int,
        default=16,
        help="also time one evaluation of this many chromosomes on the paper's 60-s scenario under "
        "the default step-size policy (multirate), per chromosome-second vs (a); 0: skip",
    )
    ap.add_argument("--json")
    args = ap.parse_args()
    _common.use_devices(args.devices)
    dt = jaxuw.SimSettings().dt
    H = args.horizon
    out = {"horizon_s": H, "dt_s": dt, "rows": []}

    # (a) solve_ivp, one chromosome (the paper's GA gains)
    one = {k: v[0] for k, v in twin_gains(np.array([[1, 19, 470, 288, 29, 47, 27]])).items()}
    twin.rollout_solve_ivp(one, 1e-3)  # warm-up
    t0 = time.perf_counter()
    sol = twin.rollout_solve_ivp(one, H)
    a_per_sim_s = (time.perf_counter() - t0) / H
    out["solve_ivp_s_per_sim_s"] = a_per_sim_s
    out["solve_ivp_nfev"] = int(sol.nfev)
    print(
        f"(a) solve_ivp RK45, 1 chromosome: {a_per_sim_s:.3f} s per simulated second ({sol.nfev} RHS calls)"
    )

    # the uniform reference grid: RK4 at dt, the same steps as the NumPy RK4 twin (b)
    cfg = from_dict({"task": {"duration": H, "eval_window": H}, "sim": {"policy": "uniform"}})
    steps = steps_per_rollout(cfg.task, cfg.sim)
    rng = np.random.default_rng(0)
    for P in (int(p) for p in args.populations.split(",")):
        genes = GA.decode(GA.random_valid(rng, P, 9), 9)
        genes[0] = [1, 19, 470, 288, 29, 47, 27]
        # (b) NumPy RK4 vectorised over the population
        t0 = time.perf_counter()
        twin.rollout_rk4(twin_gains(genes), H, dt, H)
        b = time.perf_counter() - t0
        # jaxuw
        ev, j = _common.timed_evaluation(cfg, P, GA.encode(genes, 9))
        row = {
            "population": P,
            "jaxuw_compile_s": ev.compile_s,
            "jaxuw_s_per_sim_s": j / H,
            "numpy_rk4_s_per_sim_s": b / H,
            "jaxuw_us_per_chromosome_step": 1e6 * j / (steps * P),
            "numpy_rk4_us_per_chromosome_step": 1e6 * b / (steps * P),
            "speedup_vs_numpy_rk4": b / j,
            "speedup_vs_solve_ivp_per_chromosome": a_per_sim_s * P / (j / H),
        }
        out["rows"].append(row)
        print(
            f"P={P:5d}  jaxuw {row['jaxuw_us_per_chromosome_step']:8.2f} us/chrom-step (compile "
            f"{ev.compile_s:.1f} s)  numpy-rk4 {row['numpy_rk4_us_per_chromosome_step']:8.2f}  "
            f"x{row['speedup_vs_numpy_rk4']:.1f} vs (b)  x{row['speedup_vs_solve_ivp_per_chromosome']:.0f} vs (a)",
            flush=True,
        )
    if args.scenario_population:
        P = args.scenario_population
        cfg60 = from_dict({})
        ev, j = _common.timed_evaluation(cfg60, P)
        per = j / (P * cfg60.task.duration)
        out["scenario"] = {
            "population": P,
            "policy": cfg60.sim.policy,
            "run_s": j,
            "compile_s": ev.compile_s,
            "s_per_chromosome_second": per,
            "speedup_vs_solve_ivp": a_per_sim_s / per,
        }
        print(
            f"paper scenario (60 s, {cfg60.sim.policy}), P={P}: {j:.2f} s (compile {ev.compile_s:.1f} s), "
            f"x{a_per_sim_s / per:.0f} vs (a) per chromosome-second"
        )
    _common.write_json(args.json, out)


if __name__ == "__main__":
    main()
