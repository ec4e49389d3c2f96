"""Meshes of the gouge layer: the graded interval [-L, L] (gmsh source interval.geo), the graded
2-D layer [0, W] x [-L, L] (layer.geo) and a user's gmsh .msh file.  Meshes are made (or read) by
gmsh on rank 0 and distributed by dolfinx.  The .geo sources are package data in
fem_gouge/meshes/, found through importlib.resources like the built-in scenarios, so an
installed wheel meshes as the source tree does.

    mesh = interval_mesh(comm, L=1.0, h_min=2e-3, h_max=2e-2, fine_width=0.3)
    mesh = layer_mesh(comm, W=0.5, L=1.0, h_min=1e-2, nx=50, cell_type="quadrilateral")
    mesh = from_options(comm, scn.mesh)        # the scenario's [mesh] table (msh_file honoured)
    mesh = from_options(comm, scn.mesh, layer=True)   # ... for kind = "layer"
    mesh = read_msh(comm, "band.msh")

The coordinate across the layer ("y") is the last geometric coordinate: x[0] on an interval,
x[1] on a 2-D layer (see `y_axis`).
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
from mpi4py import MPI

from . import compat
from .params import ParameterError

MESH_DIR = Path(str(resources.files("fem_gouge") / "meshes"))
INTERVAL_GEO = MESH_DIR / "interval.geo"
LAYER_GEO = MESH_DIR / "layer.geo"


def y_axis(mesh) -> int:
    """Index of the coordinate across the layer: the last geometric one."""
    return compat.gdim(mesh) - 1


def check_interval_options(L: float, h_min: float, h_max: float, fine_width: float):
    """Raise ParameterError naming the offending [mesh] option."""
    for name, value in (("L", L), ("h_min", h_min), ("h_max", h_max), ("fine_width", fine_width)):
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
            raise ParameterError(f"{name} = {value!r}: must be a finite number > 0")
    if h_min > h_max:
        raise ParameterError(f"h_min = {h_min} must not exceed h_max = {h_max}")
    if fine_width >= L:
        raise ParameterError(f"fine_width = {fine_width} must be smaller than L = {L}")
    if h_max > L:
        raise ParameterError(f"h_max = {h_max} must not exceed L = {L}")
    if 2.0 * L / h_min > 5e6:
        raise ParameterError(f"h_min = {h_min}: more than 5e6 cells on [-L, L]; refuse")


def interval_mesh(comm=MPI.COMM_WORLD, L: float = 1.0, h_min: float = 2e-3, h_max: float = 2e-2,
                  fine_width: float = 0.3, geo: Path = INTERVAL_GEO):
    """Graded mesh of [-L, L] from fem_gouge/meshes/interval.geo: h_min in |y| < fine_width,
    h_max far out, y = 0 a vertex.  Made on rank 0, distributed over comm."""
    check_interval_options(L, h_min, h_max, fine_width)
    return _mesh_geo(comm, geo, dict(L=L, h_min=h_min, h_max=h_max, fine_width=fine_width), dim=1)


CELL_TYPES = ("triangle", "quadrilateral")


def layer_mesh(comm=MPI.COMM_WORLD, W: float = 0.5, L: float = 1.0, h_min: float = 1e-2,
               h_max: float = 5e-2, fine_width: float = 0.3, nx: int = 0,
               cell_type: str = "triangle", periodic: bool = False, geo: Path = LAYER_GEO):
    """Mesh of the layer [0, W] x [-L, L] from fem_gouge/meshes/layer.geo, graded in y as
    interval_mesh.

    nx > 0: structured, the graded interval extruded along x in nx layers (so every vertical line
    of nodes is the 1-D mesh and an x-independent state is exactly representable); nx = 0:
    unstructured, isotropic cells of the graded size.  cell_type 'triangle' or 'quadrilateral'.
    periodic: the nodes of x = W are those of x = 0 moved by W (structured meshes: always).
    Made on rank 0, distributed over comm."""
    check_interval_options(L, h_min, h_max, fine_width)
    if not (isinstance(W, (int, float)) and np.isfinite(W) and W > 0):
        raise ParameterError(f"W = {W!r}: must be a finite number > 0")
    if not (isinstance(nx, int) and nx >= 0):
        raise ParameterError(f"nx = {nx!r}: must be an integer >= 0 (0: unstructured)")
    if cell_type not in CELL_TYPES:
        raise ParameterError(f"cell_type = {cell_type!r}: expected one of {', '.join(CELL_TYPES)}")
    cells_y = 2.0 * L / h_min
    cells = cells_y * nx if nx else cells_y * W / h_min * 2
    if cells > 2e7:
        raise ParameterError(f"h_min = {h_min}, nx = {nx}: about {cells:.2g} cells; refuse")
    return _mesh_geo(comm, geo, dict(W=W, L=L, h_min=h_min, h_max=h_max, fine_width=fine_width,
                                     nx=nx, quad=int(cell_type == "quadrilateral"),
                                     periodic=int(bool(periodic))), dim=2)


def _mesh_geo(comm, geo: Path, parameters: dict, dim: int):
    """Mesh the gmsh source `geo` (its ONELAB Parameters/<name> set from `parameters`) in
    dimension dim on rank 0 and distribute it over comm."""
    if not Path(geo).exists():
        raise ParameterError(f"gmsh source {geo} not found (the built-in ones are package data "
                             "in fem_gouge/meshes/: is the installation complete?)")
    ok, err = True, ""
    if comm.rank == 0:
        with compat.GmshSession() as gmsh:
            for name, value in parameters.items():
                gmsh.onelab.setNumber(f"Parameters/{name}", [float(value)])
            try:
                gmsh.open(str(geo))
                gmsh.model.mesh.generate(dim)
            except Exception as exc:  # gmsh raises a bare Exception
                ok, err = False, f"gmsh failed on {geo}: {exc}"
            ok, err = comm.bcast((ok, err), root=0)
            if not ok:
                raise ParameterError(err)
            mesh, _, _ = compat.model_to_mesh(gmsh.model, comm, 0, gdim=dim)
    else:
        ok, err = comm.bcast((ok, err), root=0)
        if not ok:
            raise ParameterError(err)
        mesh, _, _ = compat.model_to_mesh(None, comm, 0, gdim=dim)
    return mesh


def read_msh(comm, path, gdim: int | None = None, tdim: int | None = None):
    """A user's gmsh .msh file (with physical groups on its cells), read on rank 0 and distributed.

    gdim defaults to the highest dimension of the file's entities: 1 for a layer meshed as an
    interval along x, 2 for a planar layer in the x-y plane.  A 1-D mesh must lie on the x axis
    and a 2-D one in the x-y plane.  tdim: the dimension the caller needs (1 for a band, 2 for a
    layer); a file of another one is refused on every rank (rank 0 decides and broadcasts)."""
    path = Path(path)
    if comm.rank != 0:
        err, g = comm.bcast(None, root=0)
        if err is not None:
            raise ParameterError(err)
        mesh, _, _ = compat.model_to_mesh(None, comm, 0, gdim=g)
        return mesh
    with compat.GmshSession() as gmsh:
        try:
            err, g = _inspect_msh(gmsh, path, gdim, tdim)
        except Exception as exc:  # noqa: BLE001  # every rank must hear the verdict
            err, g = f"msh_file {path}: cannot inspect it: {exc}", 0
        comm.bcast((err, g), root=0)
        if err is not None:
            raise ParameterError(err)
        mesh, _, _ = compat.model_to_mesh(gmsh.model, comm, 0, gdim=g)
    return mesh


_KIND_OF_DIM = {1: ("band", "an interval along x"), 2: ("layer", "a planar layer in the x-y plane")}


def _inspect_msh(gmsh, path: Path, gdim, want_tdim=None):
    """Merge the file into the current gmsh model; (error message or None, gdim)."""
    if not path.exists():
        return f"msh_file {path}: no such file", 0
    try:
        gmsh.merge(str(path))
    except Exception as exc:  # gmsh raises a bare Exception
        return f"msh_file {path}: gmsh cannot read it: {exc}", 0
    tdim = max((d for d, _ in gmsh.model.getEntities()), default=0)
    g = gdim or tdim
    if tdim not in (1, 2):
        return f"msh_file {path}: a {tdim}-D mesh; fem_gouge needs a 1-D or 2-D one", g
    if want_tdim is not None and tdim != want_tdim:
        (kind, shape), (other, _) = _KIND_OF_DIM[want_tdim], _KIND_OF_DIM[tdim]
        return (f"msh_file {path}: a {tdim}-D mesh, but kind '{kind}' needs a {want_tdim}-D one "
                f"({shape}); {tdim}-D meshes are for kind '{other}'"), g
    if tdim not in [d for d, _ in gmsh.model.getPhysicalGroups()]:
        return (f"msh_file {path}: no physical group of dimension {tdim} (its cells); add e.g. "
                "'Physical Curve(1) = {...};' for an interval"), g
    _, x, _ = gmsh.model.mesh.getNodes()
    x = np.asarray(x).reshape(-1, 3)
    if np.abs(x[:, g:]).max(initial=0.0) > 1e-12 * max(1.0, np.abs(x).max()):
        return (f"msh_file {path}: nodes leave the {'x axis' if g == 1 else 'x-y plane'} "
                f"(gdim = {g})"), g
    return None, g


def from_options(comm, opts, layer: bool = False):
    """The mesh of a scenario's [mesh] table (MeshOptions): its msh_file, or the graded interval
    (layer False) or the graded 2-D layer [0, W] x [-L, L] (layer True; columns: nx =
    round(W / h_min))."""
    if opts.msh_file:
        mesh = read_msh(comm, opts.msh_file, tdim=2 if layer else 1)
        lo, hi = y_extent(mesh)
        tol = 1e-9 * opts.L
        if abs(lo + opts.L) > tol or abs(hi - opts.L) > tol:
            raise ParameterError(f"msh_file {opts.msh_file}: spans y in [{lo:g}, {hi:g}], but "
                                 f"L = {opts.L:g} asks for [-L, L]")
        return mesh
    if layer:
        nx = max(1, round(opts.W / opts.h_min)) if opts.columns else opts.nx
        return layer_mesh(comm, opts.W, opts.L, opts.h_min, opts.h_max, opts.fine_width, nx,
                          opts.cell_type, opts.ends == "periodic")
    return interval_mesh(comm, opts.L, opts.h_min, opts.h_max, opts.fine_width)


def y_extent(mesh):
    """(min y, max y) over the whole mesh (collective)."""
    y = mesh.geometry.x[:, y_axis(mesh)]
    comm = compat.mesh_comm(mesh)
    lo = comm.allreduce(float(y.min()) if y.size else np.inf, op=MPI.MIN)
    hi = comm.allreduce(float(y.max()) if y.size else -np.inf, op=MPI.MAX)
    return lo, hi


def cell_sizes(mesh) -> np.ndarray:
    """Local cell diameters (for reports)."""
    return compat.cell_diameters(mesh)
