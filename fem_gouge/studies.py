"""Studies built from several runs: the paper's with/without-breakage comparisons."""
from __future__ import annotations

from pathlib import Path

from . import plots
from .runner import run

BREAKAGE_CASES = {"with breakage": 0.1, "no breakage": 0.0}
# the mesh of the figures: the band scenarios' default (32 cells) is the cheapest that gets the
# stress and a(y=0) right, but draws the profiles in visible steps (docs/scenarios.md)
FIGURE_MESH = {"h_min": 2e-3, "h_max": 2e-2}


def breakage_comparison(band_scenario: str, homogeneous_scenario: str, out: Path, title: str,
                        comm=None, overrides: dict | None = None) -> Path | None:
    """Run a band scenario (with `overrides` of its options) and its homogeneous counterpart with
    and without breakage, as in Fig. 2 and Figs. 5-10; write the runs to out/kappa0=<value>/ and
    the figure out/story.png.  Returns the figure's path on rank 0 (None elsewhere); prints the
    band's key numbers."""
    from mpi4py import MPI
    comm = comm or MPI.COMM_WORLD
    out = Path(out)
    band, homogeneous, profiles = {}, {}, {}
    for label, kappa0 in BREAKAGE_CASES.items():
        result = run(band_scenario, out=out / f"kappa0={kappa0:g}",
                     overrides={**(overrides or {}), "kappa0": kappa0}, force=True, comm=comm)
        band[label] = result.series
        end = result.scenario.loading.end_strain
        homogeneous[label] = run(homogeneous_scenario, quiet=True,
                                 overrides={"kappa0": kappa0, "end_strain": end}).series
        if comm.rank == 0:
            profiles[label] = plots.read_profiles(result.out / "profiles")
    if comm.rank != 0:
        return None
    for label, series in band.items():
        i = abs(series["strain"] - 0.3).argmin()
        print(f"{band_scenario}, {label}: at strain {series['strain'][i]:.3g}, "
              f"a(y=0) = {series['a_center'][i] * 1e6:.2f} um, a(y=L) = {series['a_edge'][i] * 1e6:.2f} um, "
              f"band width {series['band_width'][i]:.3f} m, stress {series['stress'][i] / 1e6:.3f} MPa")
    return plots.band_story(band, homogeneous, profiles, out / "story.png", title=title)
