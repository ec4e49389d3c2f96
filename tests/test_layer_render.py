"""A layer-2d run through the CLI (series.csv with the band columns, fields.xdmf) and the
off-screen pyvista renders of its fields: non-empty PNGs that show the band."""
import csv

import numpy as np
import pytest

from fem_gouge import render
from fem_gouge.band_outputs import SERIES_COLUMNS


@pytest.fixture(scope="module")
def layer_run(tmp_path_factory):
    import subprocess
    from conftest import FEM_GOUGE
    tmp = tmp_path_factory.mktemp("layer")
    args = ["run", "layer-2d", "--set", "nx=4", "--set", "h_min=0.05", "--set", "h_max=0.1",
            "--set", "end_strain=0.05", "--set", "output_strains=0.02,0.05",
            "--set", "profiles=0.05", "--out", "layer", "--quiet"]
    r = subprocess.run([str(FEM_GOUGE), *args], cwd=tmp, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    return tmp / "layer"


def test_cli_writes_the_band_series_and_fields(layer_run):
    with open(layer_run / "series.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["time", "strain", *SERIES_COLUMNS, "dt", "newton_its"]
    assert float(rows[-1]["strain"]) == pytest.approx(0.05)
    assert (layer_run / "fields.xdmf").exists() and (layer_run / "profiles").is_dir()
    times = render.read_times(layer_run / "fields.xdmf")
    assert np.any(np.isclose(times * 0.1, 0.02)) and np.any(np.isclose(times * 0.1, 0.05))


def test_renders_are_non_empty_pngs(layer_run, tmp_path):
    import matplotlib.image as mpimg
    paths = render.render_strains(layer_run / "fields.xdmf", (0.02, 0.05), 0.1, tmp_path)
    assert [p.name for p in paths] == ["layer_strain_0.02.png", "layer_strain_0.05.png"]
    for p in paths:
        assert p.stat().st_size > 10_000
        img = mpimg.imread(p)
        assert img.shape[0] >= 500 and img[..., :3].std() > 0.05      # not a blank image
