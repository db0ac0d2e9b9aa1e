"""Regenerate notebooks/*.ipynb (committed without outputs). Usage: python scripts/make_notebooks.py"""

import os

import nbformat as nbf

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "notebooks")

SWITCH = """import os
# JAXUW_SMALL=1 (set by the test suite) runs everything on tiny settings, in seconds.
SMALL = os.environ.get("JAXUW_SMALL") == "1"
# the jaxuw CLI's XLA options (one device per core, one kernel per loop: docs/guide/scaling.md);
# XLA reads them once, so this runs before any JAX computation
from jaxuw.run import xla_setup
xla_setup.configure()"""


def nb(cells):
    book = nbf.v4.new_notebook()
    book.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    book.cells = [
        nbf.v4.new_markdown_cell(c[1]) if c[0] == "md" else nbf.v4.new_code_cell(c[1]) for c in cells
    ]
    return book


quickstart = nb(
    [
        (
            "md",
            "# jaxuw quickstart\n\nSimulate the paper's GA gains (paper-GA) on the paper's scenario (60 s, current stepping "
            "from 0.5 to 1.5 m/s near t = 34 s) and look at tracking and disturbance estimation.",
        ),
        ("code", SWITCH),
        (
            "code",
            """import matplotlib.pyplot as plt
import numpy as np
import jaxuw

task = jaxuw.Task(duration=4.0, eval_window=2.0) if SMALL else jaxuw.Task()
sim = jaxuw.SimSettings(policy="uniform", dt=5e-4) if SMALL else jaxuw.SimSettings()
res = jaxuw.simulate("paper-ga", task=task, sim=sim, trace=True)
res.metrics""",
        ),
        ("md", "## Tracking (paper Figs. 7–8)"),
        (
            "code",
            """tr = res.trace
fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
for j in range(2):
    axes[0, j].plot(tr["t"], tr["phi_d"][:, j], "k--", label="desired")
    axes[0, j].plot(tr["t"], tr["phi"][:, j], label="actual")
    axes[0, j].set(ylabel=f"phi{j+1} (rad)", title=f"link {j+1}")
    axes[0, j].legend()
    axes[1, j].semilogy(tr["t"], np.abs(tr["e1"][:, j]) + 1e-16)
    axes[1, j].set(xlabel="t (s)", ylabel=f"|e1,{j+1}| (rad)")
plt.tight_layout()""",
        ),
        ("md", "## Disturbance and its estimate (paper Figs. 9–10)"),
        (
            "code",
            """fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
for j in range(2):
    axes[j].plot(tr["t"], tr["f_dis"][:, j], "k", label="f_dis (drag)")
    axes[j].plot(tr["t"], tr["fhat"][:, j], "--", label="DO estimate")
    axes[j].set(ylabel=f"joint {j+1} (N m)")
    axes[j].legend()
axes[1].set_xlabel("t (s)")
plt.tight_layout()""",
        ),
        ("md", "## The PD baseline on the same scenario"),
        (
            "code",
            """pd = jaxuw.simulate(jaxuw.PAPER_PD, task=task, sim=sim)
ratio = np.array(pd.metrics["max_abs_e1_window"]) / np.array(res.metrics["max_abs_e1_window"])
print("PD / NN-DO tracking error, per link:", ratio)""",
        ),
    ]
)

tune_compare = nb(
    [
        (
            "md",
            "# A small GA, its convergence, and the comparison table\n\nThe same GA as `jaxuw tune`, driven from "
            "Python with a per-generation callback; then these tuned gains (`tuned (this run)`) vs paper-manual vs PD.",
        ),
        ("code", SWITCH),
        (
            "code",
            """import matplotlib.pyplot as plt
import jaxuw

settings = {"task": {"duration": 2.0, "eval_window": 1.0}, "sim": {"policy": "uniform", "dt": 5e-4},
            "ga": {"population": 4, "generations": 3}} if SMALL else \\
           {"task": {"duration": 20.0, "eval_window": 10.0},
            "ga": {"population": 16, "generations": 10}}
cfg = jaxuw.from_dict(settings)
log = []
result = jaxuw.tune(cfg, callback=lambda rep: log.append((rep.generation, rep.best_fitness, rep.n_diverged)))
print("best fitness", result.best_fitness, "found in generation", result.best_generation)
result.best_gains""",
        ),
        ("md", "## Convergence (paper Fig. 6)"),
        (
            "code",
            """g = [r["generation"] for r in result.history]
plt.semilogy(g, [r["best"] for r in result.history], "o-", label="best so far")
plt.semilogy(g, [r["mean"] for r in result.history], ".--", label="mean")
plt.xlabel("generation"); plt.ylabel("fitness (eq. 40)"); plt.legend();""",
        ),
        ("md", "## Comparison on the same scenario"),
        (
            "code",
            """cmp = jaxuw.compare(cfg, ga_gains=result.best_gains, out=None)
print(jaxuw.comparison_markdown(cmp["rows"], cfg))""",
        ),
    ]
)

if __name__ == "__main__":
    os.makedirs(HERE, exist_ok=True)
    nbf.write(quickstart, os.path.join(HERE, "01_quickstart.ipynb"))
    nbf.write(tune_compare, os.path.join(HERE, "02_tune_and_compare.ipynb"))
    print("wrote notebooks/01_quickstart.ipynb, notebooks/02_tune_and_compare.ipynb")
