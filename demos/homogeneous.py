"""Homogeneous shear (Sec. VIII): Figs. 2 (homogeneous curves), 3 and 4 of the paper.

Runs homogeneous-slow (gdot = 0.1 /s, chi(0) = 0.055) and homogeneous-fast (gdot = 10 /s,
chi(0) = 0.065), each with breakage (kappa0 = 0.1) and without (kappa0 = 0), and draws
    results/demos/homogeneous/fig2_stress.png   stress vs strain
    results/demos/homogeneous/fig3_energy.png   energy partition per unit strain
    results/demos/homogeneous/fig4_grain.png    grain size vs strain

    python demos/homogeneous.py
"""
from pathlib import Path

import matplotlib.pyplot as plt

import fem_gouge
from fem_gouge import plots

out = Path("results/demos/homogeneous")
out.mkdir(parents=True, exist_ok=True)

runs = {}
for name in ("homogeneous-slow", "homogeneous-fast"):
    for kappa0 in (0.1, 0.0):
        label = f"{name}, {'with' if kappa0 else 'no'} breakage"
        runs[label] = fem_gouge.run(name, overrides={"kappa0": kappa0}, quiet=True).series
        s = runs[label]["stress"]
        print(f"{label:40s} peak {s.max() / 1e6:6.2f} MPa, at strain 1: {s[-1] / 1e6:6.2f} MPa, "
              f"a = {runs[label]['a'][-1] * 1e6:6.2f} um")

fig, axes = plt.subplots(1, 2, figsize=(11, 4))
for ax, name in zip(axes, ("homogeneous-slow", "homogeneous-fast")):
    plots.stress_strain(ax, {k: v for k, v in runs.items() if k.startswith(name)})
fig.savefig(out / "fig2_stress.png", dpi=120, bbox_inches="tight")

fig, axes = plt.subplots(1, 2, figsize=(11, 4))
for ax, name in zip(axes, ("homogeneous-slow", "homogeneous-fast")):
    plots.energy_partition(ax, runs[f"{name}, with breakage"])
    ax.set_title(name)
fig.savefig(out / "fig3_energy.png", dpi=120, bbox_inches="tight")

fig, ax = plt.subplots(figsize=(6, 4))
plots.grain_size(ax, {k: v for k, v in runs.items() if "with breakage" in k})
fig.savefig(out / "fig4_grain.png", dpi=120, bbox_inches="tight")
print(f"figures in {out}/")
