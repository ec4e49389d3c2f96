"""The regime map: classification criteria, and a small sweep through the CLI."""
import csv

import numpy as np
import pytest

from fem_gouge import load
from fem_gouge.sweep import classify


def _series(band_width, a_edge):
    return {"band_width": np.array([0.0, band_width]), "a_edge": np.array([1e-4, a_edge])}


@pytest.mark.parametrize("band_width, chi_edge, a_edge, regime", [
    (1.9, 0.12, 1e-4, "homogeneous"),            # flow through 95 % of the layer
    (0.2, 0.057, 0.999e-4, "disorder-limited"),  # narrow band, undisturbed outside
    (0.9, 0.1199, 0.999e-4, "diffusion-limited"),  # chi equilibrated to the edges
    (0.9, 0.07, 0.3e-4, "diffusion-limited"),    # grains broken at the edge
])
def test_classification_criteria(band_width, chi_edge, a_edge, regime):
    assert classify(load("disorder-limited"), _series(band_width, a_edge), chi_edge) == regime


def test_sweep_finds_the_papers_two_band_types(cli, tmp_path):
    """Sec. IX: chibar 0.055 at 0.1 /s is disorder-limited, chibar 0.065 diffusion-limited
    (the paper notes the latter persists down to 0.1 /s)."""
    r = cli("sweep", "--chibar", "0.055,0.065", "--gdot", "0.1", "--breakage", "with",
            "--set", "end_strain=0.3", "--set", "h_min=0.01", "--set", "h_max=0.05",
            "--out", "map", "--quiet")
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "map" / "sweep.csv") as f:
        rows = {float(row["chibar"]): row for row in csv.DictReader(f)}
    assert rows[0.055]["regime"] == "disorder-limited"
    assert rows[0.065]["regime"] == "diffusion-limited"
    assert (tmp_path / "map" / "regime_map.png").stat().st_size > 10_000
    assert (tmp_path / "map" / "runs" / "chibar=0.055_gdot=0.1_kappa0=0.1" / "series.csv").exists()


def test_sweep_rejects_a_homogeneous_base(cli, tmp_path):
    r = cli("sweep", "--base", "homogeneous-fast", "--out", "map")
    assert r.returncode == 2 and "band scenario" in r.stderr
    assert not (tmp_path / "map").exists()
