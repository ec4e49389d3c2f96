"""ParaView's own XDMF reader opens fields.xdmf of a band and of a 2-D layer run: every time,
every field, and chi equal to what meshio reads (tests/test_band_run.py reads it with meshio).
Needs Debian's python3-paraview for /usr/bin/python3 (not installed by tools/bootstrap.sh: a
1 GB viewer is no dependency of a solver); skipped where it is missing."""
import json
import subprocess

import meshio
import numpy as np
import pytest

from fem_gouge import runner

PVPYTHON = "/usr/bin/python3"
READ = r"""
import json, sys
from paraview import simple as pv
from paraview import servermanager as sm
r = pv.XDMFReader(FileNames=[sys.argv[1]])
r.UpdatePipelineInformation()
times = list(r.TimestepValues)
r.UpdatePipeline(times[-1])
keys = sorted(r.PointData.keys())
lo, hi = r.PointData["chi"].GetRange()
print(json.dumps({"times": times, "arrays": keys, "chi_range": [lo, hi]}))
"""


def _has_paraview() -> bool:
    try:
        return subprocess.run([PVPYTHON, "-c", "import paraview.simple"],
                              capture_output=True, timeout=120).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


pytestmark = pytest.mark.skipif(not _has_paraview(), reason="python3-paraview not installed")


@pytest.mark.parametrize("name, overrides", [("disorder-limited", {"end_strain": 0.2}),
                                             ("layer-2d", {"end_strain": 0.17})])
def test_paraview_reads_the_fields(tmp_path, name, overrides):
    out = runner.run(name, out=tmp_path / name, overrides={**overrides, "plots": False},
                     quiet=True).out
    p = subprocess.run([PVPYTHON, "-c", READ, str(out / "fields.xdmf")], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    seen = json.loads(p.stdout.strip().splitlines()[-1])
    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as reader:
        reader.read_points_cells()
        steps = [reader.read_data(k) for k in range(reader.num_steps)]
    assert np.allclose(seen["times"], [t for t, _, _ in steps], rtol=1e-12)
    assert seen["arrays"] == sorted(steps[-1][1])
    chi = steps[-1][1]["chi"]
    assert np.allclose(seen["chi_range"], [chi.min(), chi.max()], rtol=1e-6)
