"""The one place where dolfinx versions differ (0.5.2 from Debian 12, 0.11 from PyPI).

Every call whose name, signature or behaviour changed between the dolfinx releases
this project supports goes through this module; the rest of the package calls only
the functions here or the parts of dolfinx that did not change
(``locate_dofs_topological``, ``dirichletbc``, ``meshtags``, ``XDMFFile.read_mesh``,
``locate_entities_boundary``, ...).

Idioms: a version gate (:data:`DOLFINX_VERSION`) where behaviour changed,
:func:`inspect.signature` where only a signature changed, ``hasattr`` where an
attribute became a property.

Numbering conventions used below:

- ``x`` has shape ``(num_nodes, gdim)`` and ``cells`` shape ``(num_cells, nodes_per_cell)``
  with *global input* node indices (``int64``), as :func:`dolfinx.mesh.create_mesh`
  takes them: each rank passes its own block of rows of ``x`` and its own cells.
- Local indices (dolfinx's local numbering on a rank, owned then ghosts) are
  ``int32``; global and input indices are ``int64``.
"""

from __future__ import annotations

import importlib
import inspect
import re
import typing
from collections.abc import Callable, Sequence

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.fem
import dolfinx.io
import dolfinx.la
import dolfinx.mesh
import ufl

from ._mpi import merge_rank_lists, sharing_ranks, symmetric_ghost_ranks

__all__ = [
    "DOLFINX_VERSION",
    "ScalarType",
    "GmshMeshData",
    "apply_lifting",
    "cell_partitioner",
    "coordinate_element",
    "cpp_mesh",
    "create_mesh",
    "create_petsc_vector",
    "dofmap_array",
    "entities_to_geometry",
    "fem_petsc",
    "form",
    "function_space",
    "geometry_dofmap",
    "ghost_mode",
    "input_global_indices",
    "keep_in_place_partitioner",
    "linear_problem",
    "model_to_mesh",
    "num_entity_dofs",
    "original_cell_index",
    "petsc_vec",
    "scatter_reverse_add",
    "set_bc",
    "tensor_function_space",
    "vector_function_space",
    "version_tuple",
    "write_meshtags",
]


def version_tuple(version: str) -> tuple[int, int, int]:
    """Parse the numeric part of a version string.

    Args:
        version: For example ``"0.5.2"`` or ``"0.11.0.post0"``.

    Returns:
        ``(major, minor, patch)``; missing parts are 0.
    """
    parts = [int(p) for p in re.findall(r"\d+", version)[:3]]
    while len(parts) < 3:
        parts.append(0)
    return (parts[0], parts[1], parts[2])


#: dolfinx version as ``(major, minor, patch)``, e.g. ``(0, 5, 2)`` or ``(0, 11, 0)``.
DOLFINX_VERSION: tuple[int, int, int] = version_tuple(dolfinx.__version__)

#: The two supported stacks: 0.5.x (Debian 12) and 0.10 or later (PyPI, 0.11 tested).
_V010 = DOLFINX_VERSION >= (0, 10, 0)
if (0, 6, 0) <= DOLFINX_VERSION < (0, 10, 0):
    raise ImportError(
        f"vnode_dolfinx supports dolfinx 0.5 and 0.10 or later, not {dolfinx.__version__}"
    )

#: PETSc scalar type used for all forms and functions (``float64`` on both stacks here).
ScalarType: type = (
    dolfinx.default_scalar_type if hasattr(dolfinx, "default_scalar_type") else PETSc.ScalarType
)


def fem_petsc() -> typing.Any:
    """Return the module ``dolfinx.fem.petsc`` (imported explicitly since 0.6).

    Returns:
        The module object.
    """
    return importlib.import_module("dolfinx.fem.petsc")


def cpp_mesh(msh: dolfinx.mesh.Mesh) -> typing.Any:
    """Return the C++ mesh object behind a Python mesh.

    Args:
        msh: A dolfinx mesh.

    Returns:
        ``msh._cpp_object`` (>= 0.7), ``msh._mesh`` (Debian's 0.5.2) or ``msh`` itself.
    """
    for name in ("_cpp_object", "_mesh"):
        obj = getattr(msh, name, None)
        if obj is not None:
            return obj
    return msh


# --------------------------------------------------------------------------------------
# Meshes
# --------------------------------------------------------------------------------------

_CELL_NAMES = {
    (1, 2): "interval",
    (2, 3): "triangle",
    (3, 4): "tetrahedron",
}


def _simplex_name(tdim: int, nodes_per_cell: int) -> str:
    try:
        return _CELL_NAMES[(tdim, nodes_per_cell)]
    except KeyError:
        raise ValueError(
            f"only P1 simplices are supported, got tdim={tdim} with {nodes_per_cell} nodes per cell"
        ) from None


def coordinate_element(cell_name: str, gdim: int) -> ufl.Mesh:
    """UFL domain with an affine (P1) vector coordinate element.

    Args:
        cell_name: ``"interval"``, ``"triangle"`` or ``"tetrahedron"``.
        gdim: Geometric dimension (``gdim >= tdim``; a triangle in 3D is a shell).

    Returns:
        A :class:`ufl.Mesh` to pass to :func:`dolfinx.mesh.create_mesh`.
    """
    if _V010:
        basix_ufl = importlib.import_module("basix.ufl")  # no basix.ufl in basix 0.5
        return ufl.Mesh(basix_ufl.element("Lagrange", cell_name, 1, shape=(gdim,)))
    cell = ufl.Cell(cell_name, geometric_dimension=gdim)
    return ufl.Mesh(ufl.VectorElement("Lagrange", cell, 1))


def ghost_mode(mode: str | dolfinx.mesh.GhostMode) -> dolfinx.mesh.GhostMode:
    """Translate ``"none"`` / ``"shared_facet"`` / ``"shared_vertex"`` to a GhostMode.

    Args:
        mode: A name or already a :class:`dolfinx.mesh.GhostMode`.

    Returns:
        The :class:`dolfinx.mesh.GhostMode` value.
    """
    if isinstance(mode, str):
        return getattr(dolfinx.mesh.GhostMode, mode)
    return mode


def cell_partitioner(mode: str | dolfinx.mesh.GhostMode = "none") -> Callable:
    """dolfinx's default graph partitioner (SCOTCH/ParMETIS/KaHIP) for a ghost mode.

    Args:
        mode: Ghost mode of the resulting mesh.

    Returns:
        A partitioner for :func:`create_mesh`.
    """
    gm = ghost_mode(mode)
    if _V010:
        return dolfinx.mesh.create_cell_partitioner(gm, 2)
    # 0.5.2: the ghost mode is a create_mesh argument, not a property of the partitioner.
    return dolfinx.cpp.mesh.create_cell_partitioner()


def _adjacency_int32(data: npt.NDArray[np.int32], offsets: npt.NDArray[np.int32]) -> typing.Any:
    return dolfinx.cpp.graph.AdjacencyList_int32(
        np.ascontiguousarray(data, dtype=np.int32), np.ascontiguousarray(offsets, dtype=np.int32)
    )


def _destinations(
    rank: int,
    num_cells: int,
    ghost_offsets: npt.NDArray[np.integer] | None,
    ghost_ranks: npt.NDArray[np.integer] | None,
) -> typing.Any:
    """Destination ranks per local cell: ``[rank, *ghost ranks of that cell]``."""
    if ghost_offsets is None or ghost_ranks is None:
        data = np.full(num_cells, rank, dtype=np.int32)
        offsets = np.arange(num_cells + 1, dtype=np.int32)
        return _adjacency_int32(data, offsets)
    ghost_offsets = np.asarray(ghost_offsets, dtype=np.int64)
    ghost_ranks = np.asarray(ghost_ranks, dtype=np.int32)
    if ghost_offsets.shape != (num_cells + 1,):
        raise ValueError(
            f"ghost_offsets has shape {ghost_offsets.shape}, but this rank passed "
            f"{num_cells} cells to create_mesh (expected shape ({num_cells + 1},))"
        )
    counts = np.diff(ghost_offsets)
    offsets = np.zeros(num_cells + 1, dtype=np.int64)
    np.cumsum(counts + 1, out=offsets[1:])
    data = np.empty(offsets[-1], dtype=np.int32)
    is_owner = np.zeros(offsets[-1], dtype=bool)
    is_owner[offsets[:-1]] = True
    data[is_owner] = rank
    data[~is_owner] = ghost_ranks[ghost_offsets[0] : ghost_offsets[-1]]
    return _adjacency_int32(data, offsets.astype(np.int32))


def keep_in_place_partitioner(
    ghost_offsets: npt.NDArray[np.integer] | None = None,
    ghost_ranks: npt.NDArray[np.integer] | None = None,
) -> Callable:
    """A partitioner that leaves every cell on the rank that passed it to create_mesh.

    The destination list of cell ``c`` is ``[this rank, *ghost ranks]``: the first
    entry is the owner, the further entries are the ranks that also hold the cell as
    a ghost. Without ghost ranks, the mesh has no ghost cells at all (whatever the
    ghost mode), which is fine for assembly but not when a rank needs the full one
    ring of its vertices.

    On dolfinx 0.5.2 (collective work inside the partitioner):

    - every cell also lists the other ranks that use one of its nodes: 0.5.2 finds
      the vertices shared between ranks only through the destinations, and without
      them each rank's part comes out as a separate, disconnected mesh. With ghost
      mode ``"none"`` these extra destinations make no ghost cells; with
      ``"shared_facet"`` they do (a vertex-sharing ghost layer, more than asked).
    - the ghost pattern between ranks is made symmetric (if rank a sends ghosts to
      rank b, b sends at least its first cell to a), because 0.5.2's ``create_mesh``
      was seen to hang with a one-way pattern on 3 ranks.

    Args:
        ghost_offsets: Shape ``(num_local_cells + 1,)``; the ghost ranks of local cell
            ``c`` are ``ghost_ranks[ghost_offsets[c]:ghost_offsets[c + 1]]``. The cells
            are those this rank passes to :func:`create_mesh`, in that order.
        ghost_ranks: Shape ``(ghost_offsets[-1],)``, ranks other than this one, each
            listed at most once per cell.

    Returns:
        A partitioner for :func:`create_mesh` on this dolfinx version.
    """

    if _V010:

        def partition(comm, nparts, cell_types, cells):  # 0.10/0.11: one array per type
            nodes_per_cell = dolfinx.cpp.mesh.cell_num_vertices(cell_types[0])
            num_cells = len(cells[0]) // nodes_per_cell
            return _destinations(comm.rank, num_cells, ghost_offsets, ghost_ranks)

        return partition

    def partition(comm, nparts, tdim, cells, ghost_mode):  # 0.5.2
        num_cells = cells.num_nodes
        offsets, ranks = ghost_offsets, ghost_ranks
        if comm.size > 1:
            flat = np.asarray(cells.array, dtype=np.int64)
            nodes = flat.reshape(num_cells, -1) if num_cells else flat.reshape(0, 0)
            offsets, ranks = merge_rank_lists(
                comm.rank, num_cells, offsets, ranks, *sharing_ranks(comm, nodes)
            )
        offsets, ranks = symmetric_ghost_ranks(comm, num_cells, offsets, ranks)
        return _destinations(comm.rank, num_cells, offsets, ranks)

    return partition


def create_mesh(
    comm: MPI.Comm,
    cells: npt.ArrayLike,
    x: npt.ArrayLike,
    *,
    partitioner: Callable | None = None,
    ghost: str | dolfinx.mesh.GhostMode = "none",
) -> dolfinx.mesh.Mesh:
    """Create a distributed P1 simplex mesh from this rank's block of cells and nodes.

    Collective. Input global node ``i`` is row ``i`` of the concatenation (in rank
    order) of all ranks' ``x``. Nothing is validated here: see
    :func:`vnode_dolfinx.bridge.meshes.validate_simplices` (dolfinx 0.5.2 hangs on
    out-of-range indices).

    Args:
        comm: Communicator of the new mesh.
        cells: Shape ``(num_local_cells, tdim + 1)``, global input node indices.
        x: Shape ``(num_local_nodes, gdim)``, node coordinates.
        partitioner: From :func:`cell_partitioner` or :func:`keep_in_place_partitioner`;
            default: dolfinx's graph partitioner with the given ghost mode.
        ghost: Ghost mode, ``"none"`` (default, as dolfinx >= 0.9) or ``"shared_facet"``.

    Returns:
        A new mesh. Cells and nodes are renumbered: use :func:`original_cell_index`
        and :func:`input_global_indices` to map back.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"x must have shape (num_nodes, gdim), got {x.shape}")
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    if cells.ndim != 2:
        raise ValueError(f"cells must have shape (num_cells, nodes_per_cell), got {cells.shape}")
    # Every rank must agree on the cell type, also ranks with no cells.
    nodes_per_cell = comm.allreduce(cells.shape[1] if cells.shape[0] > 0 else 0, op=MPI.MAX)
    gdim = comm.allreduce(x.shape[1] if x.shape[0] > 0 else 0, op=MPI.MAX)
    if cells.shape[0] == 0:
        cells = np.empty((0, nodes_per_cell), dtype=np.int64)
    if x.shape[0] == 0:
        x = np.empty((0, gdim), dtype=np.float64)
    domain = coordinate_element(_simplex_name(nodes_per_cell - 1, nodes_per_cell), gdim)
    if partitioner is None and (comm.size > 1 or not _V010):
        partitioner = cell_partitioner(ghost)
    if _V010:
        return dolfinx.mesh.create_mesh(comm, cells, domain, x, partitioner)
    return dolfinx.mesh.create_mesh(
        comm, cells, x, domain, ghost_mode=ghost_mode(ghost), partitioner=partitioner
    )


def original_cell_index(msh: dolfinx.mesh.Mesh) -> npt.NDArray[np.int64]:
    """Input global index of each local cell (owned, then ghosts).

    Args:
        msh: A mesh from :func:`create_mesh`.

    Returns:
        Shape ``(num_local_cells_incl_ghosts,)``, ``int64``: the position of the cell in
        the concatenation (in rank order) of the cells passed to :func:`create_mesh`.
    """
    oci = msh.topology.original_cell_index
    if isinstance(oci, list | tuple) and len(oci) > 0 and not np.isscalar(oci[0]):
        oci = oci[0]  # mixed-topology API: one array per cell type
    return np.asarray(oci, dtype=np.int64)


def input_global_indices(msh: dolfinx.mesh.Mesh) -> npt.NDArray[np.int64]:
    """Input global index of each local geometry node (owned, then ghosts).

    Args:
        msh: A mesh from :func:`create_mesh`.

    Returns:
        Shape ``(num_local_geometry_nodes,)``, ``int64``: row of the global input ``x``
        that became ``msh.geometry.x[i]``.
    """
    return np.asarray(msh.geometry.input_global_indices, dtype=np.int64)


def geometry_dofmap(msh: dolfinx.mesh.Mesh) -> npt.NDArray[np.int32]:
    """Geometry nodes of each local cell.

    Args:
        msh: A mesh.

    Returns:
        Shape ``(num_local_cells_incl_ghosts, nodes_per_cell)``, ``int32``, local indices
        into ``msh.geometry.x``.
    """
    g = msh.geometry
    dofmaps = getattr(g, "dofmaps", None)
    if isinstance(dofmaps, list | tuple):
        dm = dofmaps[0]
    elif callable(dofmaps):
        dm = dofmaps(0)
    else:
        dm = g.dofmap
    if hasattr(dm, "array"):  # AdjacencyList (0.5.2)
        nodes_per_cell = len(dm.links(0)) if dm.num_nodes > 0 else 0
        return np.asarray(dm.array, dtype=np.int32).reshape(-1, max(nodes_per_cell, 1))
    return np.asarray(dm, dtype=np.int32)


def dofmap_array(V: dolfinx.fem.FunctionSpace) -> npt.NDArray[np.int32]:
    """Cell-to-dof map of a function space (blocks: one entry per node, not per component).

    Args:
        V: A function space.

    Returns:
        Shape ``(num_local_cells_incl_ghosts, dofs_per_cell)``, ``int32`` local block
        indices; component ``k`` of block ``b`` is ``b * V.dofmap.index_map_bs + k``.
    """
    lst = V.dofmap.list
    if hasattr(lst, "array"):  # AdjacencyList (0.5.2)
        n = V.dofmap.dof_layout.num_dofs
        return np.asarray(lst.array, dtype=np.int32).reshape(-1, n)
    return np.asarray(lst, dtype=np.int32)


def num_entity_dofs(layout: typing.Any, dim: int) -> int:
    """Number of dofs on each entity of dimension ``dim`` of a cell.

    Args:
        layout: ``V.dofmap.dof_layout``.
        dim: Entity dimension (0: vertices, ..., tdim: the cell).

    Returns:
        The count (``num_entity_dofs(dim)`` on 0.5.2; ``len(entity_dofs(dim, 0))`` later).
    """
    if hasattr(layout, "num_entity_dofs"):
        return int(layout.num_entity_dofs(dim))
    return len(layout.entity_dofs(dim, 0))


def entities_to_geometry(
    msh: dolfinx.mesh.Mesh, dim: int, entities: npt.NDArray[np.int32]
) -> npt.NDArray[np.int32]:
    """Geometry nodes of mesh entities (e.g. boundary facets), not reoriented.

    Args:
        msh: A mesh.
        dim: Topological dimension of the entities.
        entities: Shape ``(n,)``, local entity indices.

    Returns:
        Shape ``(n, nodes_per_entity)``, local indices into ``msh.geometry.x``.
    """
    entities = np.ascontiguousarray(entities, dtype=np.int32)
    if hasattr(dolfinx.mesh, "entities_to_geometry"):
        return np.asarray(dolfinx.mesh.entities_to_geometry(msh, dim, entities, False))
    return np.asarray(dolfinx.cpp.mesh.entities_to_geometry(cpp_mesh(msh), dim, entities, False))


class GmshMeshData(typing.NamedTuple):
    """What :func:`model_to_mesh` returns on every dolfinx version."""

    mesh: dolfinx.mesh.Mesh
    cell_tags: typing.Any
    facet_tags: typing.Any


def model_to_mesh(model: typing.Any, comm: MPI.Comm, rank: int = 0, gdim: int = 3) -> GmshMeshData:
    """Convert a gmsh model (held on ``rank``) into a distributed dolfinx mesh.

    The model must have physical groups for its cells (0.5.2 requires them).

    Args:
        model: ``gmsh.model`` on ``rank``; ignored elsewhere.
        comm: Communicator of the new mesh.
        rank: Rank that holds the model.
        gdim: Geometric dimension.

    Returns:
        Mesh, cell tags and facet tags (facet tags may be ``None`` on 0.11 when the
        model tags no facets).
    """
    if hasattr(dolfinx.io, "gmsh") and hasattr(dolfinx.io.gmsh, "model_to_mesh"):
        data = dolfinx.io.gmsh.model_to_mesh(model, comm, rank, gdim=gdim)
        return GmshMeshData(data.mesh, data.cell_tags, data.facet_tags)
    gmshio = importlib.import_module("dolfinx.io.gmshio")
    msh, ct, ft = gmshio.model_to_mesh(model, comm, rank, gdim=gdim)
    return GmshMeshData(msh, ct, ft)


def write_meshtags(xdmf: dolfinx.io.XDMFFile, tags: typing.Any, msh: dolfinx.mesh.Mesh) -> None:
    """Write mesh tags to an open XDMF file.

    Args:
        xdmf: File opened for writing, with the mesh already written.
        tags: Mesh tags of ``msh``.
        msh: Their mesh.
    """
    params = inspect.signature(xdmf.write_meshtags).parameters
    if len(params) >= 2:
        xdmf.write_meshtags(tags, msh.geometry)
    else:
        xdmf.write_meshtags(tags)


# --------------------------------------------------------------------------------------
# Function spaces and vectors
# --------------------------------------------------------------------------------------


def function_space(
    msh: dolfinx.mesh.Mesh, family: str = "Lagrange", degree: int = 1
) -> dolfinx.fem.FunctionSpace:
    """Scalar space, e.g. P1 (``"Lagrange", 1``) or DG0 (``"DG", 0``).

    Args:
        msh: Mesh.
        family: Element family.
        degree: Polynomial degree.

    Returns:
        The function space.
    """
    if hasattr(dolfinx.fem, "functionspace"):
        return dolfinx.fem.functionspace(msh, (family, degree))
    return dolfinx.fem.FunctionSpace(msh, (family, degree))


def vector_function_space(
    msh: dolfinx.mesh.Mesh, family: str = "Lagrange", degree: int = 1, dim: int | None = None
) -> dolfinx.fem.FunctionSpace:
    """Vector-valued space with ``dim`` components (default: ``gdim``).

    Args:
        msh: Mesh.
        family: Element family.
        degree: Polynomial degree.
        dim: Number of components; default the geometric dimension.

    Returns:
        The blocked function space (block size ``dim``).
    """
    dim = msh.geometry.dim if dim is None else dim
    if hasattr(dolfinx.fem, "functionspace"):
        return dolfinx.fem.functionspace(msh, (family, degree, (dim,)))
    return dolfinx.fem.VectorFunctionSpace(msh, (family, degree), dim=dim)


def component_dirichletbc(
    V: dolfinx.fem.FunctionSpace,
    component: int,
    blocks: npt.NDArray[np.integer],
    value: float = 0.0,
) -> typing.Any:
    """Constant Dirichlet condition on one component of a blocked P1 vector space.

    Args:
        V: The blocked space (block size ``bs``).
        component: The held component ``c`` in ``[0, bs)``.
        blocks: Local node blocks whose component ``c`` is held, shape ``(k,)``.
        value: The prescribed value of the component (0: homogeneous).

    Returns:
        A ``DirichletBC`` on ``V.sub(c)`` whose dofs are ``bs * blocks + c`` (the
        sub-space's dofs are the parent's unrolled dofs in both dolfinx versions).
    """
    bs = V.dofmap.index_map_bs
    dofs = (np.asarray(blocks, dtype=np.int32) * bs + component).astype(np.int32)
    return dolfinx.fem.dirichletbc(ScalarType(value), dofs, V.sub(component))


def tensor_function_space(
    msh: dolfinx.mesh.Mesh,
    family: str = "DG",
    degree: int = 0,
    shape: tuple[int, int] | None = None,
) -> dolfinx.fem.FunctionSpace:
    """Tensor-valued space, e.g. DG0 ``(gdim, gdim)`` for per-cell stresses.

    Args:
        msh: Mesh.
        family: Element family.
        degree: Polynomial degree.
        shape: Value shape; default ``(gdim, gdim)``.

    Returns:
        The function space.
    """
    gdim = msh.geometry.dim
    shape = (gdim, gdim) if shape is None else tuple(shape)
    if hasattr(dolfinx.fem, "functionspace"):
        return dolfinx.fem.functionspace(msh, (family, degree, shape))
    return dolfinx.fem.TensorFunctionSpace(msh, (family, degree), shape=shape)


def petsc_vec(u: dolfinx.fem.Function) -> PETSc.Vec:
    """The PETSc vector (ghosted, sharing memory) of a Function.

    Args:
        u: A function.

    Returns:
        ``u.x.petsc_vec`` (>= 0.9) or ``u.vector`` (older).
    """
    vec = getattr(u.x, "petsc_vec", None)
    return vec if vec is not None else u.vector


def create_petsc_vector(V: dolfinx.fem.FunctionSpace) -> PETSc.Vec:
    """A new ghosted PETSc vector laid out like the dofs of ``V`` (for assembly).

    Args:
        V: A function space.

    Returns:
        A ghosted ``PETSc.Vec`` with ``size_local * bs`` owned entries.
    """
    im, bs = V.dofmap.index_map, V.dofmap.index_map_bs
    if hasattr(dolfinx.la, "create_petsc_vector"):  # 0.5 - 0.8
        return dolfinx.la.create_petsc_vector(im, bs)
    la_petsc = importlib.import_module("dolfinx.la.petsc")
    return la_petsc.create_vector([(im, bs)])


def scatter_reverse_add(u: dolfinx.fem.Function) -> None:
    """Add ghost contributions of ``u`` into their owners (collective).

    Args:
        u: A function whose ghost entries hold contributions to add.
    """
    mode = (
        dolfinx.la.InsertMode.add
        if hasattr(dolfinx.la, "InsertMode")
        else dolfinx.la.ScatterMode.add
    )
    u.x.scatter_reverse(mode)


# --------------------------------------------------------------------------------------
# Forms and linear algebra
# --------------------------------------------------------------------------------------


def form(
    ufl_form: typing.Any,
    *,
    form_compiler_options: dict | None = None,
    jit_options: dict | None = None,
) -> typing.Any:
    """Compile a UFL form (``jit_params``/``form_compiler_params`` on 0.5.2).

    Args:
        ufl_form: A UFL form (or a list of them).
        form_compiler_options: Options for ffcx.
        jit_options: Options for the JIT (e.g. ``{"cache_dir": ...}``).

    Returns:
        A dolfinx form.
    """
    params = inspect.signature(dolfinx.fem.form).parameters
    kwargs: dict[str, typing.Any] = {}
    if form_compiler_options:
        key = (
            "form_compiler_options"
            if "form_compiler_options" in params
            else ("form_compiler_params")
        )
        kwargs[key] = form_compiler_options
    if jit_options:
        kwargs["jit_options" if "jit_options" in params else "jit_params"] = jit_options
    return dolfinx.fem.form(ufl_form, **kwargs)


def apply_lifting(
    b: PETSc.Vec,
    a: Sequence[typing.Any],
    bcs: Sequence[Sequence[typing.Any]],
    x0: Sequence[PETSc.Vec] | None = None,
    alpha: float = 1.0,
) -> None:
    """``b -= alpha * A_j (g_j - x0_j)`` for the Dirichlet conditions (``scale=`` on 0.5.2).

    Args:
        b: Right-hand side vector.
        a: Bilinear forms, one per block.
        bcs: Dirichlet conditions, one list per block.
        x0: Optional current solution vectors.
        alpha: Scale factor.
    """
    fp = fem_petsc()
    if "alpha" in inspect.signature(fp.apply_lifting).parameters:
        fp.apply_lifting(b, a, bcs=bcs, x0=x0 if x0 is not None else None, alpha=alpha)
    else:
        fp.apply_lifting(b, a, bcs=bcs, x0=list(x0) if x0 is not None else [], scale=alpha)


def set_bc(
    b: PETSc.Vec,
    bcs: Sequence[typing.Any],
    x0: PETSc.Vec | None = None,
    alpha: float = 1.0,
) -> None:
    """``b[bc dofs] = alpha * (g - x0)`` (``scale=`` on 0.5.2).

    Args:
        b: Vector.
        bcs: Dirichlet conditions.
        x0: Optional current solution vector.
        alpha: Scale factor.
    """
    fp = fem_petsc()
    if "alpha" in inspect.signature(fp.set_bc).parameters:
        fp.set_bc(b, bcs, x0, alpha=alpha)
    else:
        fp.set_bc(b, bcs, x0, scale=alpha)


_problem_counter = 0


def linear_problem(
    a: typing.Any,
    L: typing.Any,
    bcs: Sequence[typing.Any] = (),
    *,
    petsc_options: dict | None = None,
    prefix: str | None = None,
    u: dolfinx.fem.Function | None = None,
) -> typing.Any:
    """A :class:`dolfinx.fem.petsc.LinearProblem` on either version.

    Args:
        a: Bilinear UFL form.
        L: Linear UFL form.
        bcs: Dirichlet conditions.
        petsc_options: PETSc options, e.g. ``{"ksp_type": "preonly", "pc_type": "lu"}``.
        prefix: PETSc options prefix (required since 0.10; a unique one is made if
            ``None``).
        u: Optional solution function.

    Returns:
        The problem; ``problem.solve()`` returns the solution Function on both versions
        (0.11's ``LinearProblem.solve`` returns it too).
    """
    global _problem_counter
    fp = fem_petsc()
    params = inspect.signature(fp.LinearProblem.__init__).parameters
    kwargs: dict[str, typing.Any] = {"bcs": list(bcs), "petsc_options": petsc_options or {}}
    if u is not None:
        kwargs["u"] = u
    if "petsc_options_prefix" in params:
        if prefix is None:
            _problem_counter += 1
            prefix = f"vnode_linear_problem_{_problem_counter}_"
        kwargs["petsc_options_prefix"] = prefix
    return fp.LinearProblem(a, L, **kwargs)


def same_space(msh: dolfinx.mesh.Mesh, V: dolfinx.fem.FunctionSpace) -> dolfinx.fem.FunctionSpace:
    """The space of ``V``'s element on another mesh of the same cell type.

    Args:
        msh: The new mesh.
        V: A function space on some mesh.

    Returns:
        A function space with the same element on ``msh``.
    """
    element = V.ufl_element()
    if hasattr(dolfinx.fem, "functionspace"):
        return dolfinx.fem.functionspace(msh, element)
    return dolfinx.fem.FunctionSpace(msh, element)
