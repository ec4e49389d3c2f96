"""The graded interval mesh (fem_gouge/meshes/interval.geo) and reading a user's .msh file."""
import numpy as np
import pytest
from mpi4py import MPI

from fem_gouge import mesh as M
from fem_gouge import scenario
from fem_gouge.params import ParameterError

COMM = MPI.COMM_WORLD


def test_interval_is_graded_symmetric_and_has_a_vertex_at_zero():
    mesh = M.interval_mesh(COMM, L=1.0, h_min=1e-2, h_max=5e-2, fine_width=0.3)
    y = np.sort(mesh.geometry.x[:, 0])
    assert M.y_extent(mesh) == (-1.0, 1.0)
    assert 0.0 in y
    np.testing.assert_allclose(y, -y[::-1], atol=1e-14)
    h = np.diff(y)
    mid = 0.5 * (y[1:] + y[:-1])
    assert h[np.abs(mid) < 0.3].max() <= 1.01e-2
    assert h[np.abs(mid) > 0.3 + 0.35 + 5e-2].min() >= 0.95 * 5e-2
    assert np.max(h[1:] / h[:-1]) < 1.25                       # smooth grading


@pytest.mark.parametrize("opts,name", [
    (dict(h_min=0.1, h_max=0.01), "h_min"),
    (dict(fine_width=1.0), "fine_width"),
    (dict(h_max=2.0), "h_max"),
    (dict(h_min=-1.0), "h_min"),
])
def test_bad_options_name_the_option(opts, name):
    kw = dict(L=1.0, h_min=1e-2, h_max=5e-2, fine_width=0.3)
    kw.update(opts)
    with pytest.raises(ParameterError, match=name):
        M.interval_mesh(COMM, **kw)


def _write_msh(path, L=1.0, h=0.1):
    import gmsh
    gmsh.initialize(readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    for k, v in dict(L=L, h_min=h, h_max=h, fine_width=0.5 * L).items():
        gmsh.onelab.setNumber(f"Parameters/{k}", [v])
    gmsh.open(str(M.INTERVAL_GEO))
    gmsh.model.mesh.generate(1)
    gmsh.write(str(path))
    gmsh.finalize()


def test_read_msh_and_scenario_msh_file(tmp_path):
    path = tmp_path / "band.msh"
    if COMM.rank == 0:
        _write_msh(path)
    COMM.barrier()
    mesh = M.read_msh(COMM, path)
    assert mesh.geometry.dim == 1 and M.y_extent(mesh) == (-1.0, 1.0)
    scn = scenario.load("disorder-limited").with_options(msh_file=str(path))
    assert M.from_options(COMM, scn.mesh).topology.index_map(1).size_global == \
        mesh.topology.index_map(1).size_global
    with pytest.raises(ParameterError, match="L = 2"):
        M.from_options(COMM, scenario.load("disorder-limited").with_options(
            msh_file=str(path), L=2.0, fine_width=0.5).mesh)
    with pytest.raises(ParameterError, match="no such file"):
        M.read_msh(COMM, tmp_path / "missing.msh")
