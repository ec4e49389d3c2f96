"""PNG figures of a run, in the layout of the paper's Figs. 2-10 (matplotlib, off screen)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

MPA = 1e-6


def _per_strain(series, column):
    """d(column)/d(strain) between consecutive rows, at the rows' midpoints."""
    g = np.asarray(series["strain"])
    e = np.asarray(series[column])
    dg = np.diff(g)
    ok = dg > 0
    return 0.5 * (g[1:] + g[:-1])[ok], (np.diff(e)[ok] / dg[ok])


def stress_strain(ax, curves: dict):
    """Fig. 2: stress against strain, one curve per label."""
    for label, series in curves.items():
        ax.plot(series["strain"], np.asarray(series["stress"]) * MPA, label=label)
    ax.set_xlabel("shear strain $\\gamma = \\dot\\gamma t$")
    ax.set_ylabel("shear stress $s$ (MPa)")
    ax.legend()


def energy_partition(ax, series):
    """Fig. 3: stress, and plastic work, compaction and fracture per unit strain."""
    g, plastic = _per_strain(series, "plastic_work")
    _, compaction = _per_strain(series, "compaction_work")
    _, fracture = _per_strain(series, "fracture_energy")
    ax.plot(series["strain"], np.asarray(series["stress"]) * MPA, "r-", label="$s$")
    ax.plot(g, plastic * MPA, "m-", lw=1, label="$s\\dot\\gamma^{pl}/\\dot\\gamma$")
    ax.plot(g, compaction * MPA, "b--", label="$p\\dot V/(V_0\\dot\\gamma)$")
    ax.plot(g, (compaction + fracture) * MPA, "-.", color="orange",
            label="$(p\\dot V + \\dot U_G)/(V_0\\dot\\gamma)$")
    ax.fill_between(g, compaction * MPA, (compaction + fracture) * MPA, color="orange", alpha=0.3,
                    label="fracture energy")
    ax.fill_between(g, (compaction + fracture) * MPA, plastic * MPA, color="cyan", alpha=0.3,
                    label="heat")
    ax.set_xlabel("shear strain")
    ax.set_ylabel("MPa (energy per unit volume per unit strain)")
    ax.legend(fontsize=7)


def grain_size(ax, curves: dict, column="a"):
    """Fig. 4: grain size against strain."""
    for label, series in curves.items():
        ax.semilogy(series["strain"], np.asarray(series[column]) * 1e6, label=label)
    ax.set_xlabel("shear strain")
    ax.set_ylabel("grain size $a$ ($\\mu$m)")
    ax.legend()


def read_profiles(directory: Path) -> dict:
    """{strain: {column: array}} from profiles/strain_<value>.csv."""
    from .output import read_series
    profiles = {float(path.stem.split("_", 1)[1]): read_series(path)
                for path in Path(directory).glob("strain_*.csv")}
    return dict(sorted(profiles.items()))


def profile_panels(axes, profiles: dict, title=""):
    """Figs. 5-10: gdot_pl, a and chi across the layer at several strains."""
    for strain, p in profiles.items():
        axes[0].plot(p["y"], p["gdot_pl"], label=f"$\\gamma$ = {strain:g}")
        axes[1].semilogy(p["y"], p["a"] * 1e6)
        axes[2].plot(p["y"], p["chi"])
    for ax, label in zip(axes, ("$\\dot\\gamma^{pl}$ (1/s)", "$a$ ($\\mu$m)", "$\\chi$")):
        ax.set_xlabel("$y$ (m)")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    if title:
        axes[0].set_title(title)


def band_story(band: dict, homogeneous: dict, profiles: dict, path: Path, title: str) -> Path:
    """Fig. 2 (band and homogeneous, with and without breakage) beside the profiles of Figs. 5-10
    (gdot_pl, a, chi across the layer; with breakage left, without right).
    band, homogeneous: {label: series}; profiles: {label: read_profiles(...)}."""
    fig = plt.figure(figsize=(14, 10))
    grid = fig.add_gridspec(3, 3)
    ax = fig.add_subplot(grid[0, 0])
    stress_strain(ax, {**{f"band, {k}": v for k, v in band.items()},
                       **{f"homogeneous, {k}": v for k, v in homogeneous.items()}})
    ax.set_title(title)
    ax = fig.add_subplot(grid[1, 0])
    grain_size(ax, {f"band, {k}": v for k, v in band.items()}, "a_center")
    ax.set_title("$a$ at y = 0")
    ax = fig.add_subplot(grid[2, 0])
    for k, v in band.items():
        ax.plot(v["strain"], v["band_width"], label=f"band width, {k}")
        ax.plot(v["strain"], v["comminuted_width"], "--", label=f"comminuted width, {k}")
    ax.set_xlabel("shear strain")
    ax.set_ylabel("width (m)")
    ax.legend(fontsize=7)
    for col, (label, prof) in enumerate(profiles.items(), start=1):
        axes = [fig.add_subplot(grid[row, col]) for row in range(3)]
        profile_panels(axes, prof, title=label)
    return _save(fig, Path(path))


REGIME_STYLE = {"homogeneous": ("o", "tab:green"), "disorder-limited": ("s", "tab:red"),
                "diffusion-limited": ("^", "tab:blue"), "failed": ("x", "black")}


def regime_map(rows: list, path: Path, base=None) -> Path:
    """The regime of each sweep run in the (gdot, chibar) plane, with and without breakage;
    the paper's two band scenarios are circled."""
    kappas = sorted({r["kappa0"] for r in rows}, reverse=True)
    fig, axes = plt.subplots(1, len(kappas), figsize=(6 * len(kappas), 4.5), squeeze=False)
    for ax, kappa0 in zip(axes[0], kappas):
        for regime, (marker, color) in REGIME_STYLE.items():
            pts = [(r["gdot"], r["chibar"]) for r in rows
                   if r["kappa0"] == kappa0 and r["regime"] == regime]
            if pts:
                ax.scatter(*zip(*pts), marker=marker, color=color, s=90, label=regime)
        for gdot, chibar, name in ((0.1, 0.055, "Sec. IX A"), (10.0, 0.065, "Sec. IX B")):
            ax.scatter([gdot], [chibar], s=300, facecolors="none", edgecolors="k")
            ax.annotate(name, (gdot, chibar), textcoords="offset points", xytext=(8, 8), fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel("imposed strain rate $\\dot\\gamma$ (1/s)")
        ax.set_ylabel("initial compactivity $\\bar\\chi$")
        ax.set_title(f"$\\kappa_0$ = {kappa0:g}" + (" (no breakage)" if kappa0 == 0 else ""))
        ax.legend(fontsize=8)
    return _save(fig, Path(path))


def plot_run(scn, series: dict, directory: Path, companions: dict | None = None) -> list[Path]:
    """The PNG figures of one run, into directory; returns their paths."""
    directory = Path(directory)
    paths = []
    me = "with breakage" if scn.params.kappa0 > 0 else "no breakage"
    curves = {f"{scn.name} ({me})": series, **(companions or {})}

    fig, ax = plt.subplots(figsize=(6, 4))
    stress_strain(ax, curves)
    ax.set_title(f"Fig. 2: {scn.name}, $\\dot\\gamma$ = {scn.loading.gdot:g}/s")
    paths.append(_save(fig, directory / "stress_strain.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    energy_partition(ax, series)
    ax.set_title(f"Fig. 3: energy partition, {scn.name}")
    paths.append(_save(fig, directory / "energy.png"))

    a_column = "a" if "a" in series else "a_center"
    fig, ax = plt.subplots(figsize=(6, 4))
    grain_size(ax, {k: v for k, v in curves.items() if a_column in v}, a_column)
    if "a_edge" in series:
        ax.semilogy(series["strain"], np.asarray(series["a_edge"]) * 1e6, "--", label="a at y = L")
        ax.legend()
    ax.set_title(f"Fig. 4: grain size, {scn.name}")
    paths.append(_save(fig, directory / "grain_size.png"))

    profiles = read_profiles(directory / "profiles")
    if profiles:
        fig, axes = plt.subplots(1, 3, figsize=(13, 4))
        profile_panels(axes, profiles, title=f"{scn.name} ({me})")
        paths.append(_save(fig, directory / "profiles.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
