"""PNG figures of a run, in the layout of the paper's Figs. 2-10 (matplotlib, off screen).

The figures are drawn with matplotlib's object API (matplotlib.figure.Figure on a
FigureCanvasAgg): no pyplot and so no backend selection or global figure registry, fixed margins
instead of tight_layout (which draws every figure twice), legends at fixed places instead of
loc="best" (which searches every data point), and matplotlib is imported only when a figure is
drawn, so importing this module (read_profiles, the sweep's workers) costs nothing.
benchmarks/startup.py measures what the figures add to a run.

The drawing functions (stress_strain, energy_partition, grain_size, profile_panels) take any
matplotlib Axes, also pyplot's (demos/homogeneous.py).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

MPA = 1e-6
DPI = 120
# zlib level of the PNGs: level 1 writes these line plots ~5x faster than the default 6, for
# files ~1.3x larger (~40-100 kB)
PNG_COMPRESSION = 1
# margins (fractions of the figure) that fit the tick labels and axis labels of these figures
MARGINS = dict(left=0.12, right=0.97, bottom=0.12, top=0.91, wspace=0.3, hspace=0.35)


def _per_strain(series, column):
    """d(column)/d(strain) between consecutive rows, at the rows' midpoints."""
    g = np.asarray(series["strain"])
    e = np.asarray(series[column])
    dg = np.diff(g)
    ok = dg > 0
    return 0.5 * (g[1:] + g[:-1])[ok], (np.diff(e)[ok] / dg[ok])


def stress_strain(ax, curves: dict, loc="best"):
    """Fig. 2: stress against strain, one curve per label."""
    for label, series in curves.items():
        ax.plot(series["strain"], np.asarray(series["stress"]) * MPA, label=label)
    ax.set_xlabel("shear strain γ = γ̇t")
    ax.set_ylabel("shear stress s (MPa)")
    ax.legend(loc=loc)


def energy_partition(ax, series, loc="best"):
    """Fig. 3: stress, and plastic work, compaction and fracture per unit strain."""
    g, plastic = _per_strain(series, "plastic_work")
    _, compaction = _per_strain(series, "compaction_work")
    _, fracture = _per_strain(series, "fracture_energy")
    ax.plot(series["strain"], np.asarray(series["stress"]) * MPA, "r-", label="s")
    ax.plot(g, plastic * MPA, "m-", lw=1, label="s·γ̇ᵖˡ/γ̇")
    ax.plot(g, compaction * MPA, "b--", label="p·V̇/(V₀·γ̇)")
    ax.plot(g, (compaction + fracture) * MPA, "-.", color="orange",
            label="(p·V̇ + U̇ɢ)/(V₀·γ̇)")
    ax.fill_between(g, compaction * MPA, (compaction + fracture) * MPA, color="orange", alpha=0.3,
                    label="fracture energy")
    ax.fill_between(g, (compaction + fracture) * MPA, plastic * MPA, color="cyan", alpha=0.3,
                    label="heat")
    ax.set_xlabel("shear strain")
    ax.set_ylabel("MPa (energy per unit volume per unit strain)")
    ax.legend(fontsize=7, loc=loc)


def grain_size(ax, curves: dict, column="a", loc="best"):
    """Fig. 4: grain size against strain."""
    for label, series in curves.items():
        ax.plot(series["strain"], np.asarray(series[column]) * 1e6, label=label)
    log_y(ax)
    ax.set_xlabel("shear strain")
    ax.set_ylabel("grain size a (μm)")
    ax.legend(loc=loc)


def read_profiles(directory: Path) -> dict:
    """{strain: {column: array}} from profiles/strain_<value>.csv."""
    from .output import read_series
    profiles = {float(path.stem.split("_", 1)[1]): read_series(path)
                for path in Path(directory).glob("strain_*.csv")}
    return dict(sorted(profiles.items()))


def profile_panels(axes, profiles: dict, title="", loc="best"):
    """Figs. 5-10: gdot_pl, a and chi across the layer at several strains."""
    for strain, p in profiles.items():
        axes[0].plot(p["y"], p["gdot_pl"], label=f"γ = {strain:g}")
        axes[1].plot(p["y"], p["a"] * 1e6)
        axes[2].plot(p["y"], p["chi"])
    log_y(axes[1])
    for ax, label in zip(axes, ("γ̇ᵖˡ (1/s)", "a (μm)", "χ")):
        ax.set_xlabel("y (m)")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7, loc=loc)
    if title:
        _title(axes[0], title)


def band_story(band: dict, homogeneous: dict, profiles: dict, path: Path, title: str) -> Path:
    """Fig. 2 (band and homogeneous, with and without breakage) beside the profiles of Figs. 5-10
    (gdot_pl, a, chi across the layer; with breakage left, without right).
    band, homogeneous: {label: series}; profiles: {label: read_profiles(...)}."""
    fig = _figure((14, 10), left=0.06, right=0.98, bottom=0.06, top=0.96)
    grid = fig.add_gridspec(3, 3)
    ax = fig.add_subplot(grid[0, 0])
    stress_strain(ax, {**{f"band, {k}": v for k, v in band.items()},
                       **{f"homogeneous, {k}": v for k, v in homogeneous.items()}})
    ax.set_title(title)
    ax = fig.add_subplot(grid[1, 0])
    grain_size(ax, {f"band, {k}": v for k, v in band.items()}, "a_center")
    ax.set_title("a at y = 0")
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
    width = 6 * len(kappas)
    # margins in inches: the y tick labels and label at the left, "Sec. IX B" at the right
    fig = _figure((width, 4.5), left=0.8 / width, right=1 - 0.6 / width, bottom=0.13, top=0.92)
    for i, kappa0 in enumerate(kappas):
        ax = fig.add_subplot(1, len(kappas), i + 1)
        for regime, (marker, color) in REGIME_STYLE.items():
            pts = [(r["gdot"], r["chibar"]) for r in rows
                   if r["kappa0"] == kappa0 and r["regime"] == regime]
            if pts:
                ax.scatter(*zip(*pts), marker=marker, color=color, s=90, label=regime)
        for gdot, chibar, name in ((0.1, 0.055, "Sec. IX A"), (10.0, 0.065, "Sec. IX B")):
            ax.scatter([gdot], [chibar], s=300, facecolors="none", edgecolors="k")
            ax.annotate(name, (gdot, chibar), textcoords="offset points", xytext=(8, 8), fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel("imposed strain rate γ̇ (1/s)")
        ax.set_ylabel("initial compactivity χ̄")
        ax.set_title(f"κ₀ = {kappa0:g}" + (" (no breakage)" if kappa0 == 0 else ""))
        ax.legend(fontsize=8)
    return _save(fig, Path(path))


def sensitivity_heatmap(rows: list, parameters: list, observables: list, path: Path,
                        title: str = "") -> Path:
    """Sobol' indices (fem_gouge.sensitivity: rows of observable, parameter, S1, ST) as two
    heat maps, parameters x observables, S1 beside ST; an observable without indices (NaN)
    is grey."""
    width = 2 * (1.2 + 0.55 * len(observables))
    height = 1.6 + 0.3 * len(parameters)       # 1.2 in of it for the rotated names below
    fig = _figure((width, height), left=0.9 / width, right=0.98, bottom=1.2 / height,
                  top=1 - 0.35 / height, wspace=0.05)
    for k, key in enumerate(("S1", "ST")):
        grid = np.full((len(parameters), len(observables)), np.nan)
        for r in rows:
            grid[parameters.index(r["parameter"]), observables.index(r["observable"])] = r[key]
        ax = fig.add_subplot(1, 2, k + 1)
        ax.set_facecolor("0.85")
        ax.imshow(np.clip(grid, 0.0, 1.0), vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=6,
                        color="k" if v > 0.5 else "w")
        ax.set_xticks(range(len(observables)))
        ax.set_xticklabels(observables, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(parameters)))
        ax.set_yticklabels(parameters if k == 0 else [], fontsize=8)
        _title(ax, f"{'first-order' if key == 'S1' else 'total'} index {key}"
               + (f": {title}" if title else ""))
    return _save(fig, Path(path))


def sensitivity_convergence(rows: list, parameters: list, observables: list,
                            path: Path) -> Path:
    """The total indices ST of each observable against the number of base points (rows of
    fem_gouge.sensitivity's convergence table), one panel per observable, one line per
    parameter with its bootstrap interval."""
    cols = 4
    nrows = -(-len(observables) // cols)
    fig = _figure((3.2 * cols, 2.4 * nrows), left=0.06, right=0.86, bottom=0.08, top=0.95,
                  wspace=0.3, hspace=0.45)
    for k, name in enumerate(observables):
        ax = fig.add_subplot(nrows, cols, k + 1)
        for p in parameters:
            pts = sorted((r["n_base"], r["ST"], r["ST_conf"]) for r in rows
                         if r["observable"] == name and r["parameter"] == p)
            n, st, conf = (np.array(c, dtype=float) for c in zip(*pts))
            ax.errorbar(n, st, yerr=conf, marker="o", ms=3, capsize=2, label=p)
        ax.set_xscale("log", base=2)
        ax.set_ylim(-0.1, 1.1)
        ax.set_xlabel("base points N", fontsize=7)
        ax.tick_params(labelsize=7)
        _title(ax, f"ST: {name}")
        if k == cols - 1:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return _save(fig, Path(path))


def plot_run(scn, series: dict, directory: Path, companions: dict | None = None) -> list[Path]:
    """The PNG figures of one run, into directory; returns their paths."""
    directory = Path(directory)
    paths = []
    me = "with breakage" if scn.params.kappa0 > 0 else "no breakage"
    curves = {f"{scn.name} ({me})": series, **(companions or {})}

    fig = _figure((6, 4))
    ax = fig.add_subplot()
    # the stress rises from 0 at the left, peaks and falls to a plateau: the lower right is free
    stress_strain(ax, curves, loc="lower right")
    _title(ax, f"Fig. 2: {scn.name}, γ̇ = {scn.loading.gdot:g}/s")
    paths.append(_save(fig, directory / "stress_strain.png"))

    fig = _figure((6, 4), left=0.13)
    ax = fig.add_subplot()
    energy_partition(ax, series, loc="upper right")
    _title(ax, f"Fig. 3: energy partition, {scn.name}")
    paths.append(_save(fig, directory / "energy.png"))

    a_column = "a" if "a" in series else "a_center"
    fig = _figure((6, 4))
    ax = fig.add_subplot()
    grain_size(ax, {k: v for k, v in curves.items() if a_column in v}, a_column, loc="center right")
    if "a_edge" in series:
        ax.plot(series["strain"], np.asarray(series["a_edge"]) * 1e6, "--", label="a at y = L")
        ax.legend(loc="center right")
    _title(ax, f"Fig. 4: grain size, {scn.name}")
    paths.append(_save(fig, directory / "grain_size.png"))

    profiles = read_profiles(directory / "profiles")
    if profiles:
        fig = _figure((13, 4), left=0.055, right=0.99, wspace=0.25)
        axes = [fig.add_subplot(1, 3, i) for i in (1, 2, 3)]
        profile_panels(axes, profiles, title=f"{scn.name} ({me})", loc="upper right")
        paths.append(_save(fig, directory / "profiles.png"))
    return paths


def fit_curves(strain, values: dict, sigma: dict, curves: dict, path: Path) -> Path:
    """A calibration (fem_gouge.calibrate): each observable's data (with error bars where
    given) and the best-fit model, one panel each."""
    labels = {"stress": ("shear stress s (MPa)", MPA), "grain_size": ("grain size a (µm)", 1e6),
              "volume_strain": ("volume strain ΔV/V₀ (%)", 100.0)}
    names = list(values)
    fig = _figure((5.0 * len(names), 4.0), left=0.12 / len(names), wspace=0.3)
    for i, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1)
        label, unit = labels[name]
        y = np.asarray(values[name])
        ok = np.isfinite(y)
        err = None if name not in sigma else np.asarray(sigma[name])[ok] * unit
        ax.errorbar(np.asarray(strain)[ok], y[ok] * unit, yerr=err, fmt=".", ms=3, lw=0.6,
                    color="0.4", label="data")
        ax.plot(strain, np.asarray(curves[name]) * unit, "r-", label="model, best fit")
        ax.set_xlabel("shear strain γ")
        ax.set_ylabel(label)
        ax.legend(loc="lower left" if name == "volume_strain" else "upper right")
    return _save(fig, path)


def corner_plot(samples, names, best, path: Path) -> Path:
    """The posterior samples of a calibration as a corner plot (the `corner` package), the
    best fit marked."""
    import corner
    fig = _figure((2.2 * len(names) + 1,) * 2)         # corner sets its own margins
    one = len(names) == 1        # corner 2.3 cannot mark truths on a single panel: done here
    corner.corner(np.asarray(samples), labels=list(names), truths=None if one else list(best),
                  fig=fig, quantiles=[0.16, 0.5, 0.84], show_titles=True, title_fmt=".3g")
    if one:
        fig.axes[0].axvline(best[0], color="#4682b4")
    return _save(fig, path)


def log_y(ax):
    """A logarithmic y axis with plain labels at 1, 2 and 5 times the powers of ten and no minor
    ticks: matplotlib's default draws ~10 minor ticks per decade (each tick is a few artists, the
    most costly part of these figures) and writes its labels as mathtext."""
    from matplotlib.ticker import LogLocator, NullLocator, StrMethodFormatter
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(StrMethodFormatter("{x:g}"))
    ax.yaxis.set_minor_locator(NullLocator())


def _title(ax, text):
    """The title at its default place (an explicit y: matplotlib does not then measure the tick
    labels again to move a title clear of an x axis at the top, which these figures do not have)."""
    ax.set_title(text, y=1.0)


def _figure(size, **margins):
    """A Figure of size (inches) on its own Agg canvas, with MARGINS updated by margins."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=size, dpi=DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(**{**MARGINS, **margins})
    return fig


def _save(fig, path: Path) -> Path:
    """Write the PNG under a temporary name and rename it into place, so that a figure is never
    seen half-written (`fem-gouge plot` redraws the figures of a published directory)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fig.canvas.print_png(tmp, pil_kwargs={"compress_level": PNG_COMPRESSION})
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
