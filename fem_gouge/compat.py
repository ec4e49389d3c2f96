"""Every dolfinx-version-specific call of fem_gouge, and nothing else (dolfinx 0.5.2 and 0.9).

Moving to a newer dolfinx should be a change to this file only: the rest of the package calls
these thin wrappers and never `dolfinx.fem.FunctionSpace`, `u.vector`, `gmshio` & co. directly
(the XDMF index fix of fem_gouge.output takes its topology names from here too).  What is the
same in every supported version is used directly elsewhere: UFL's form language (forms.py,
laws.py) and petsc4py's Vec, Mat (CSR access of the bordered matrix), SNES, KSP and PC calls
(solver.py).  Known renames in later versions are noted next to each wrapper.
"""
from __future__ import annotations

import inspect

import numpy as np
import ufl
from dolfinx import cpp as _cpp, fem, io, mesh as _mesh
from dolfinx.fem import petsc as fem_petsc
from petsc4py import PETSc

ScalarType = PETSc.ScalarType
# 0.7+: fem.functionspace, basix.ufl elements (ufl.VectorElement is gone), geometry.bb_tree
_NEW_API = hasattr(fem, "functionspace")
# 0.6+: fem.form(..., jit_options=) (was jit_params=)
_JIT_OPTIONS = "jit_options" in inspect.signature(fem.form).parameters


def _cpp_object(obj):
    """The C++ object of a form or mesh: 0.9 wraps both (obj._cpp_object); 0.5.2 wraps a mesh
    (obj._mesh) and subclasses a form (the form is its own C++ object)."""
    for name in ("_cpp_object", "_mesh"):
        if hasattr(obj, name):
            return getattr(obj, name)
    return obj


# --- meshes ------------------------------------------------------------------------------------
class GmshSession:
    """gmsh initialised quietly on this rank for the duration of a with-block (the gmsh module
    inside).  gmsh sets SIGINT to SIG_DFL (4.8: when imported; 4.13: in initialize()), and
    4.13's finalize() never puts the old handler back (initialize() assigns its
    prev_interrupt_handler without `global`): the handler is saved and restored here.  4.9+
    has isInitialized; with 4.8 a session always initialises."""

    def __enter__(self):
        import signal
        self._sigint = signal.getsignal(signal.SIGINT)
        import gmsh
        self.gmsh = gmsh
        is_initialized = getattr(gmsh, "isInitialized", None)
        self._owner = not (is_initialized and is_initialized())
        if self._owner:
            gmsh.initialize(readConfigFiles=False)
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("fem_gouge")
        return gmsh

    def __exit__(self, *exc):
        import signal
        try:
            self.gmsh.model.remove()
            if self._owner:
                self.gmsh.finalize()
        finally:
            if self._sigint is not None:
                signal.signal(signal.SIGINT, self._sigint)


def model_to_mesh(model, comm, rank: int, gdim: int):
    """dolfinx mesh (and cell, facet tags) from a gmsh model living on `rank` (0.7+: returns the
    same triple; 0.8+: a MeshData named tuple, and gmshio moved arguments).  Ghosted by shared
    facets in every version (0.5's default; 0.7+ ghosts nothing unless asked), so that interior
    facet integrals (the elastic layer's chi diffusion) see the facets between ranks."""
    from dolfinx.io import gmshio
    if _NEW_API:
        partitioner = _mesh.create_cell_partitioner(_mesh.GhostMode.shared_facet)
        return gmshio.model_to_mesh(model, comm, rank, gdim=gdim, partitioner=partitioner)
    return gmshio.model_to_mesh(model, comm, rank, gdim=gdim)


def num_cells_global(mesh) -> int:
    return mesh.topology.index_map(mesh.topology.dim).size_global


def num_cells_local(mesh) -> int:
    return mesh.topology.index_map(mesh.topology.dim).size_local


def mesh_comm(mesh):
    return mesh.comm


def gdim(mesh) -> int:
    return mesh.geometry.dim


# --- spaces and functions -------------------------------------------------------------------
def p1_space(mesh, components: int = 1):
    """Continuous P1 space: scalar (components=1) or `components` P1 fields blocked per node
    (0.7+: fem.functionspace(mesh, ("Lagrange", 1, (components,))))."""
    if _NEW_API:
        return fem.functionspace(mesh, ("Lagrange", 1) if components == 1
                                 else ("Lagrange", 1, (components,)))
    if components == 1:
        return fem.FunctionSpace(mesh, ("CG", 1))
    element = ufl.VectorElement("CG", mesh.ufl_cell(), 1, dim=components)
    return fem.FunctionSpace(mesh, element)


def p1_component_space(V):
    """(Q, nodes): the scalar P1 space of one component of the blocked P1 space V (V itself
    if it is scalar) and, for each local dof of Q (owned, then ghosts), its node in V."""
    if V.dofmap.index_map_bs == 1:
        return V, np.arange(V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts)
    Q, dofs = V.sub(0).collapse()
    dofs = np.asarray(dofs)
    if np.any(dofs % V.dofmap.index_map_bs):
        raise RuntimeError("unexpected dof layout of the collapsed P1 component space")
    return Q, dofs // V.dofmap.index_map_bs


def mixed_space(mesh, parts):
    """The mixed space of `parts`, each (family, degree, components): ("CG", 1, 1) a scalar P1
    field, ("DG", 0, 2) a cell-wise constant 2-vector (0.7+: basix.ufl.mixed_element of
    basix.ufl.element(family, cell, degree, shape=...) and fem.functionspace)."""
    if _NEW_API:
        import basix.ufl
        elements = [basix.ufl.element("Lagrange", mesh.basix_cell(), d, discontinuous=f == "DG",
                                      shape=(n,) if n > 1 else ())
                    for f, d, n in parts]
        return fem.functionspace(mesh, basix.ufl.mixed_element(elements))
    elements = [ufl.FiniteElement(f, mesh.ufl_cell(), d) if n == 1
                else ufl.VectorElement(f, mesh.ufl_cell(), d, dim=n) for f, d, n in parts]
    return fem.FunctionSpace(mesh, ufl.MixedElement(elements))


def sub_space_dofs(V, i: int):
    """(Vi, dofs): a space Vi of the element of sub-space i of the mixed space V, on V's mesh,
    and for each local dof of Vi (owned, then ghosts; blocked per node for a vector sub-space)
    its local dof in V.  The two dofmaps are matched cell by cell instead of by
    V.sub(i).collapse(), whose dof reordering on 0.5.2 (graph::reorder_gps) grows like the
    square of the cells for the DG0 2-vector sub-space (169 s at 3.2e5 cells)."""
    sub = V.sub(i)
    element = sub.ufl_element()
    Vi = fem.functionspace(V.mesh, element) if _NEW_API else fem.FunctionSpace(V.mesh, element)
    bs = Vi.dofmap.index_map_bs
    blocks = _cells_by_row(Vi.dofmap.list)               # (cells, nodes): the blocks of Vi
    parent = _cells_by_row(sub.dofmap.list)              # the dofs of V, per cell
    if parent.shape == blocks.shape and bs > 1 and sub.dofmap.bs == bs:
        parent = (parent[:, :, None] * bs + np.arange(bs)).reshape(len(parent), -1)
    if parent.shape != (blocks.shape[0], blocks.shape[1] * bs):
        raise RuntimeError(f"sub-space {i}: {parent.shape} dofs of V per cell for "
                           f"{blocks.shape} blocks of size {bs}")
    im = Vi.dofmap.index_map
    dofs = np.full((im.size_local + im.num_ghosts) * bs, -1, dtype=np.int64)
    dofs[(blocks[:, :, None] * bs + np.arange(bs)).ravel()] = parent.ravel()
    if dofs.min(initial=0) < 0:
        raise RuntimeError(f"sub-space {i}: a dof belongs to no local cell")
    return Vi, dofs


def function(V, name: str | None = None):
    return fem.Function(V, name=name) if name else fem.Function(V)


def constant(mesh, value: float):
    return fem.Constant(mesh, ScalarType(value))


def set_constant(c, value: float):
    c.value = value


def constant_value(c) -> float:
    return float(c.value)


def constant_array(c) -> np.ndarray:
    """The 0-d array holding the value of Constant c (its storage, not a copy): reading and
    writing it is what constant_value and set_constant do, without their per-call cost.  Valid
    while c lives."""
    return c.value


def block_size(V) -> int:
    return V.dofmap.index_map_bs


def owned_nodes(V) -> int:
    """Number of locally owned nodes (blocks) of V."""
    return V.dofmap.index_map.size_local


def global_nodes(V) -> int:
    return V.dofmap.index_map.size_global


def node_range(V):
    """Global index range (start, stop) of the locally owned nodes of V."""
    return tuple(V.dofmap.index_map.local_range)


def num_ghost_nodes(V) -> int:
    return V.dofmap.index_map.num_ghosts


def dof_coordinates(V) -> np.ndarray:
    """Coordinates (n_nodes_local_with_ghosts, 3) of the nodes of V."""
    return V.tabulate_dof_coordinates()


def cell_dofs_array(V) -> np.ndarray:
    """The dofs of all local cells, one cell after the other (0.8+: V.dofmap.list is a 2-d array)."""
    dofs = V.dofmap.list
    return dofs.ravel() if isinstance(dofs, np.ndarray) else dofs.array


def values(u) -> np.ndarray:
    """The local array (owned then ghost entries, blocked per node) of a Function."""
    return u.x.array


def scatter_forward(u):
    """Update the ghost entries of u from their owners."""
    u.x.scatter_forward()


def interpolation_points(V) -> np.ndarray:
    """Reference interpolation points of V's element (0.7+: V.element.interpolation_points())."""
    pts = V.element.interpolation_points
    return pts() if callable(pts) else pts


def expression(expr, V):
    """A compiled UFL expression evaluated at the interpolation points of V."""
    return fem.Expression(expr, interpolation_points(V))


def interpolate(u, expr_or_function):
    u.interpolate(expr_or_function)


# --- forms and assembly ---------------------------------------------------------------------
def form(a, jit_params: dict | None = None):
    if _JIT_OPTIONS:
        return fem.form(a, jit_options=jit_params or {})
    return fem.form(a, jit_params=jit_params or {})


def vertex_measure(mesh):
    """dx with the vertex (nodal, 'lumped') quadrature rule.

    FFCx 0.5.0 breaks the built-in "vertex" rule on intervals (representation.py returns the
    interval's points instead of assigning them), so on intervals the same trapezoidal rule is
    given as a custom rule; FFCx 0.5 has no vertex rule for quadrilaterals, so theirs (weight
    1/4 per vertex) is custom too; triangles and tetrahedra use "vertex"."""
    cellname = mesh.ufl_cell().cellname()
    if cellname == "interval":
        md = {"quadrature_rule": "custom", "quadrature_degree": 1,
              "quadrature_points": ((0.0,), (1.0,)), "quadrature_weights": (0.5, 0.5)}
    elif cellname == "quadrilateral":
        md = {"quadrature_rule": "custom", "quadrature_degree": 1,
              "quadrature_points": ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)),
              "quadrature_weights": (0.25, 0.25, 0.25, 0.25)}
    else:
        md = {"quadrature_rule": "vertex", "quadrature_degree": 1}
    return ufl.Measure("dx", domain=mesh, metadata=md)


def gauss_measure(mesh, degree: int, kind: str = "dx"):
    """dx (kind 'dS': the interior facets) with a fixed Gauss degree (so that UFL never
    estimates a huge one from exp())."""
    return ufl.Measure(kind, domain=mesh, metadata={"quadrature_degree": int(degree)})


def assemble_scalar_local(M) -> float:
    """Rank-local value of a compiled functional; callers must allreduce.  (The C++ assembler
    directly: the Python wrapper costs as much as assembling a 1-D band.)"""
    M = _cpp_object(M)
    return float(_cpp.fem.assemble_scalar(M, _cpp.fem.pack_constants(M),
                                          _cpp.fem.pack_coefficients(M)))


def create_vector(L) -> PETSc.Vec:
    """A ghosted PETSc vector for the compiled linear form L."""
    return fem_petsc.create_vector(L)


def assemble_vector_into(b: PETSc.Vec, L):
    """b <- assembled L, owned entries complete (ghost contributions added to their owners).
    On one rank b has no ghosts: its array is its local form, and there is nothing to add."""
    if b.comm.size == 1:
        _assemble_vector_array(b.array_w, L)
        return
    with b.localForm() as b_local:
        _assemble_vector_array(b_local.array_w, L)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)


def _assemble_vector_array(array: np.ndarray, L):
    """array (owned and ghost entries) <- the local contributions to L."""
    array.fill(0.0)
    L = _cpp_object(L)
    _cpp.fem.assemble_vector(array, L, _cpp.fem.pack_constants(L), _cpp.fem.pack_coefficients(L))


def create_matrix(a) -> PETSc.Mat:
    return fem_petsc.create_matrix(a)


def assemble_matrix_into(A: PETSc.Mat, a):
    A.zeroEntries()
    fem_petsc.assemble_matrix(A, a)
    A.assemble()


# --- output -----------------------------------------------------------------------------------
# topology names dolfinx writes into XDMF that the XDMF standard (and ParaView's reader of it)
# spell otherwise
XDMF_TOPOLOGY_NAMES = {"PolyLine": "Polyline"}
# the XInclude namespace as dolfinx writes it: 0.5.2 the standard's http://, 0.9 https:// (which
# no XInclude processor knows)
XDMF_XINCLUDE_NAMESPACES = ("http://www.w3.org/2001/XInclude", "https://www.w3.org/2001/XInclude")


class XDMFWriter:
    """An XDMF time series of P1 functions on one mesh (0.7+: same API)."""

    def __init__(self, comm, path, mesh):
        self._file = io.XDMFFile(comm, str(path), "w")
        self._file.write_mesh(mesh)

    def write_function(self, u, t: float):
        self._file.write_function(u, t)

    def close(self):
        self._file.close()


def cell_diameters(mesh) -> np.ndarray:
    """Diameters of the locally owned cells."""
    from dolfinx import cpp
    tdim = mesh.topology.dim
    n = mesh.topology.index_map(tdim).size_local
    return cpp.mesh.h(_cpp_object(mesh), tdim, np.arange(n, dtype=np.int32))


def cell_midpoints(mesh) -> np.ndarray:
    """Midpoints (n, 3) of the locally owned cells."""
    from dolfinx import mesh as dmesh
    tdim = mesh.topology.dim
    n = mesh.topology.index_map(tdim).size_local
    return dmesh.compute_midpoints(mesh, tdim, np.arange(n, dtype=np.int32))


def rectangle_mesh(comm, x0, y0, x1, y1, nx: int, ny: int):
    """Structured triangle mesh of [x0, x1] x [y0, y1] (tests and quick 2-D checks)."""
    from dolfinx import mesh as dmesh
    return dmesh.create_rectangle(comm, [np.array([x0, y0]), np.array([x1, y1])], [nx, ny])


# --- point evaluation -----------------------------------------------------------------------------
def first_colliding_cells(mesh, points: np.ndarray) -> np.ndarray:
    """For each point (n, 3), a local cell containing it, or -1 (0.7+: bb_tree(mesh, tdim))."""
    from dolfinx import geometry
    if _NEW_API:
        tree = geometry.bb_tree(mesh, mesh.topology.dim)
        candidates = geometry.compute_collisions_points(tree, points)
    else:
        tree = geometry.BoundingBoxTree(mesh, mesh.topology.dim)
        candidates = geometry.compute_collisions(tree, points)
    cells = geometry.compute_colliding_cells(mesh, candidates, points)
    out = np.full(len(points), -1, dtype=np.int32)
    for i in range(len(points)):
        links = cells.links(i)
        if len(links):
            out[i] = links[0]
    return out


def eval_at(u, points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Values (n, value size) of the Function u at points (n, 3) inside the local cells (0.5 and
    0.9: Function.eval flattens the result of a single point to (value size,))."""
    return np.reshape(u.eval(points, cells), (len(points), -1))


# --- partition-independent numbering (checkpoints) --------------------------------------------
def cell_name(mesh) -> str:
    return mesh.ufl_cell().cellname()


def _cells_by_row(adjacency) -> np.ndarray:
    """An adjacency list of one cell type as a (cells, nodes per cell) array (0.7+: the geometry
    dofmap is such an array already; V.dofmap.list too from 0.8)."""
    if isinstance(adjacency, np.ndarray):
        return adjacency.reshape(adjacency.shape[0], -1)
    offsets = np.asarray(adjacency.offsets)
    width = int(offsets[1] - offsets[0]) if len(offsets) > 1 else 0
    return np.asarray(adjacency.array).reshape(-1, max(width, 1))


def geometry_original_indices(mesh) -> np.ndarray:
    """For each local geometry node of mesh (owned, then ghosts), its index in the input mesh
    (the gmsh model): the same on any number of ranks (0.8+: mesh.geometry.input_global_indices,
    unchanged)."""
    return np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)


def owned_geometry_nodes(mesh) -> int:
    """Number of locally owned geometry nodes (they come first in geometry.x)."""
    return mesh.geometry.index_map().size_local


def geometry_coordinates(mesh) -> np.ndarray:
    """Coordinates (local geometry nodes, 3) of the mesh nodes."""
    return mesh.geometry.x


def cell_geometry_nodes(mesh) -> np.ndarray:
    """(local cells incl. ghosts, nodes per cell): local geometry node indices of each cell."""
    return _cells_by_row(mesh.geometry.dofmap)


def original_cell_indices(mesh) -> np.ndarray:
    """For each local cell of mesh (owned, then ghosts), its index in the input mesh (the
    cells as the gmsh model, or create_rectangle on rank 0, listed them): the same on any
    number of ranks.  0.5.2 and 0.9 both have topology.original_cell_index (0.9: one array while
    the topology has one cell type); where the Python Topology does not forward it, its C++
    object has it."""
    topology = mesh.topology
    index = getattr(topology, "original_cell_index", None)
    if index is None:
        index = _cpp_object(topology).original_cell_index
    index = np.asarray(index, dtype=np.int64)
    im = topology.index_map(topology.dim)
    if index.shape != (im.size_local + im.num_ghosts,):
        raise RuntimeError(f"original_cell_index has {index.shape} entries for "
                           f"{im.size_local + im.num_ghosts} local cells")
    return index


def dg0_original_cell_indices(V) -> np.ndarray:
    """For each local block of the DG0 space V (owned, then ghosts; one block per cell), the
    input index of its cell (original_cell_indices)."""
    blocks = cell_dofs_array(V)
    cells = original_cell_indices(V.mesh)
    if blocks.shape != cells.shape:
        raise RuntimeError(f"{blocks.size} DG0 blocks for {cells.size} cells: not a DG0 space")
    out = np.empty_like(cells)
    out[blocks] = cells
    return out


def p1_original_node_indices(V) -> np.ndarray:
    """For each local node (block) of the P1 space V (owned, then ghosts), the input index of
    its mesh node (geometry_original_indices): P1 dofs and the nodes of an affine mesh sit at
    the same positions of each cell's dof lists (adios4dolfinx's mapping).  The coordinates of
    the two are compared, so a layout that breaks this assumption fails loudly."""
    mesh = V.mesh
    dofs = _cells_by_row(V.dofmap.list)
    geo = cell_geometry_nodes(mesh)
    if dofs.shape != geo.shape:
        raise RuntimeError(f"P1 dofs {dofs.shape} and mesh nodes {geo.shape} per cell differ: "
                           "not a P1 space on an affine mesh")
    im = V.dofmap.index_map
    out = np.full(im.size_local + im.num_ghosts, -1, dtype=np.int64)
    out[dofs.ravel()] = geometry_original_indices(mesh)[geo.ravel()]
    if out.min(initial=0) < 0:
        raise RuntimeError("a node of the P1 space belongs to no local cell")
    x_dof = dof_coordinates(V)[dofs.ravel()]
    x_geo = geometry_coordinates(mesh)[geo.ravel()]
    if not np.allclose(x_dof, x_geo, rtol=0, atol=1e-12 * max(1.0, np.abs(x_geo).max(initial=0))):
        raise RuntimeError("P1 dofs and mesh nodes are not at the same positions of the cells")
    return out
