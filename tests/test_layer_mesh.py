"""The graded 2-D layer mesh (fem_gouge/meshes/layer.geo): structured meshes carry the 1-D
interval mesh on every vertical line, unstructured ones are graded toward y = 0, quadrilaterals,
bad options, and a user's layer .msh file."""
import numpy as np
import pytest
from mpi4py import MPI

from fem_gouge import compat
from fem_gouge import mesh as M
from fem_gouge import scenario
from fem_gouge.params import ParameterError

COMM = MPI.COMM_WORLD
OPTS = dict(L=1.0, h_min=2e-2, h_max=1e-1, fine_width=0.3)


def all_coordinates(mesh):
    return np.vstack(COMM.allgather(mesh.geometry.x[:, :2]))


@pytest.mark.parametrize("cell_type", ["triangle", "quadrilateral"])
def test_structured_layer_extrudes_the_interval_mesh(cell_type):
    layer = M.layer_mesh(COMM, W=0.4, nx=4, cell_type=cell_type, **OPTS)
    y1 = np.sort(np.concatenate(COMM.allgather(M.interval_mesh(COMM, **OPTS).geometry.x[:, 0])))
    xy = all_coordinates(layer)
    cells_y = len(y1) - 1
    assert compat.num_cells_global(layer) == 4 * cells_y * (2 if cell_type == "triangle" else 1)
    assert layer.ufl_cell().cellname() == cell_type
    for x in np.linspace(0.0, 0.4, 5):
        column = np.unique(np.round(xy[np.abs(xy[:, 0] - x) < 1e-12, 1], 14))
        np.testing.assert_allclose(column, y1, atol=1e-13)
    assert M.y_extent(layer) == (-1.0, 1.0)


def test_columns_follow_W_and_h_min():
    """[mesh] columns = true: nx = round(W / h_min) columns, each h_min wide, whatever W and
    h_min are set to; refused beside an nx of its own."""
    base = scenario.load("layer-2d").with_options(nx=0, columns=True, **OPTS)
    for W, h_min in ((0.4, 2e-2), (0.3, 5e-2)):
        layer = M.from_options(COMM, base.with_options(W=W, h_min=h_min).mesh, layer=True)
        x = np.unique(np.round(all_coordinates(layer)[:, 0], 12))
        np.testing.assert_allclose(x, np.linspace(0.0, W, round(W / h_min) + 1), atol=1e-12)
    with pytest.raises(ParameterError, match="columns = true and nx = 4"):
        base.with_options(nx=4)


def test_point_values_keep_their_shape_for_a_single_point():
    """compat.eval_at gives (n, value size) for n = 1 too (dolfinx's Function.eval flattens one
    point's values): a rank that holds a single point of the mid-line (band_outputs.MidLine,
    seen with elastic-weak-spot at h_min 0.1 on 2 ranks) samples it like any other."""
    layer = M.layer_mesh(COMM, W=0.4, nx=4, **OPTS)
    u = compat.function(compat.p1_space(layer, 1), "u")
    compat.interpolate(u, lambda x: 1.0 + x[0] + 2.0 * x[1])
    points = np.array([[0.2, 0.1, 0.0], [0.3, -0.5, 0.0]])
    cells = compat.first_colliding_cells(layer, points)
    for k in range(len(points)):
        if cells[k] >= 0:
            values = compat.eval_at(u, points[k:k + 1], cells[k:k + 1])
            assert values.shape == (1, 1)
            assert values[0, 0] == pytest.approx(1.0 + points[k, 0] + 2.0 * points[k, 1])


@pytest.mark.parametrize("cell_type", ["triangle", "quadrilateral"])
def test_unstructured_layer_is_graded_toward_the_mid_plane(cell_type):
    layer = M.layer_mesh(COMM, W=0.5, nx=0, cell_type=cell_type, **OPTS)
    assert layer.ufl_cell().cellname() == cell_type
    h = M.cell_sizes(layer)
    mid = compat.cell_midpoints(layer)[:, 1]
    fine = COMM.allreduce(float(h[np.abs(mid) < 0.25].max(initial=0.0)), op=MPI.MAX)
    coarse = COMM.allreduce(float(h[np.abs(mid) > 0.8].min(initial=np.inf)), op=MPI.MIN)
    assert fine <= 2.0 * OPTS["h_min"] * (1.5 if cell_type == "quadrilateral" else 1.0)
    assert coarse >= 0.5 * OPTS["h_max"]
    xy = all_coordinates(layer)
    assert np.any(np.abs(xy[:, 1]) < 1e-14)           # y = 0 is a mesh line
    assert xy[:, 0].min() == 0.0 and abs(xy[:, 0].max() - 0.5) < 1e-14


@pytest.mark.parametrize("opts,name", [
    (dict(W=-1.0), "W"), (dict(nx=-2), "nx"), (dict(cell_type="hexagon"), "cell_type"),
    (dict(h_min=0.5, h_max=0.1), "h_min"),
])
def test_bad_layer_options_name_the_option(opts, name):
    kw = dict(W=0.5, nx=2, **OPTS)
    kw.update(opts)
    with pytest.raises(ParameterError, match=name):
        M.layer_mesh(COMM, **kw)


def test_layer_msh_file_is_accepted(tmp_path):
    path = tmp_path / "layer.msh"
    if COMM.rank == 0:
        import gmsh
        gmsh.initialize(readConfigFiles=False)
        gmsh.option.setNumber("General.Terminal", 0)
        for k, v in dict(W=0.3, nx=3, quad=0, **OPTS).items():   # ONELAB values persist
            gmsh.onelab.setNumber(f"Parameters/{k}", [float(v)])
        gmsh.open(str(M.LAYER_GEO))
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
        gmsh.finalize()
    COMM.barrier()
    scn = scenario.load("layer-2d").with_options(msh_file=str(path))
    mesh = M.from_options(COMM, scn.mesh, layer=True)
    assert mesh.geometry.dim == 2 and M.y_extent(mesh) == (-1.0, 1.0)
    assert compat.num_cells_global(mesh) == compat.num_cells_global(
        M.layer_mesh(COMM, W=0.3, nx=3, **OPTS))
