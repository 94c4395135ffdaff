"""The fracture step: which cells break, and with which cut (paper section 7).

:class:`Fracture` holds the options (validated up front against a parent mesh) and
turns a cut state plus per-cell Cauchy stresses into a new cut state. Pure NumPy; the
MPI wrapper is :func:`vnode_dolfinx.fracture.body.fracture_body_step`.

A step, on the state before the step (decisions of one step never see each other):

1. smooth the stress and apply the Rankine condition to the biased tensor
   (:mod:`~vnode_dolfinx.fracture.criterion`);
2. for each breaking cell outside the no-crack region, try the candidate cuts allowed
   with its present cuts (4 corner + 3 quad cuts of a tetrahedron, 3 corner cuts of a
   triangle). Edges that have an embedded node keep it (snapping to the crack of the
   neighbours); the other edges are cut by the plane of normal ``n`` (the fracture
   normal) through the mean of the candidate's existing nodes (the centroid if none).
   A candidate whose plane misses an edge that needs a new node is dropped.
   A candidate *extends* a crack when one of its edges already has an embedded node.
   Quality ``|n_cut . n|`` (minus ``quad_penalty`` for quads) must reach
   ``min_quality``; the best extending candidate wins. A cell with no extending
   candidate may start a new crack only if it is an allowed initiation point;
3. prescored cells (nodal level set ``phi``) use the cut ``phi`` gives them, with
   fractions from the nodal values;
4. new embedded nodes proposed for the same edge by two cells: the cell with the
   smaller key (global id) wins, so the result does not depend on the partition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._log import get_logger, world_rank

from ..core.cutstate import CutState
from ..core.mesh import ParentMesh
from .criterion import (
    bit_edge_order,
    edge_points,
    face_adjacency,
    local_lam,
    normals_from_points,
    per_cell,
    per_cut_threshold,
    propagation_direction,
    rankine,
    smooth_stress,
    unit_directions,
)
from .grain import GrainField, world_grain

_log = get_logger(__name__)

__all__ = ["Fracture", "Decisions"]


def _grain_tensor(grain, nc: int, gdim: int) -> npt.NDArray[np.float64] | None:
    """The grain option as ``(nc, gdim, gdim)`` tensors (directions: ``g g^T``)."""
    if grain is None:
        return None
    if isinstance(grain, GrainField):
        grain = grain.tensor
    a = np.asarray(grain, dtype=np.float64)
    if a.ndim == 3:
        if a.shape != (nc, gdim, gdim) or not np.isfinite(a).all():
            raise ValueError(
                f"grain: a tensor field must be finite with shape ({nc}, "
                f"{gdim}, {gdim}), got {a.shape}"
            )
        return 0.5 * (a + np.swapaxes(a, 1, 2))
    g = unit_directions("grain", a, nc, gdim)
    return g[:, :, None] * g[:, None, :]


def _regions(labels, budgets, nc: int):
    """Validated ``(nc,)`` region labels and ``(r,)`` budgets."""
    lab = np.asarray(labels)
    if lab.shape != (nc,) or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(
            f"initiation_regions: must be integer labels of shape ({nc},) (one "
            f"per cell, -1 for none), got {lab.dtype} {lab.shape}"
        )
    if (lab < -1).any():
        raise ValueError(f"initiation_regions: labels must be >= -1, got {int(lab.min())}")
    if budgets is None:
        raise ValueError("region_budgets: required with initiation_regions")
    b = np.asarray(budgets)
    nr = int(lab.max()) + 1 if nc else 0
    if (
        b.ndim > 1
        or (b.ndim == 1 and len(b) < nr)
        or (b.size and (not np.all(np.mod(b, 1) == 0) or (b < 0).any()))
    ):
        raise ValueError(
            f"region_budgets: must be non-negative integers, a scalar or one "
            f"per region label (at least {nr}), got {b.tolist()!r}"
        )
    return lab.astype(np.int64), b.astype(np.int64)


@dataclass(frozen=True)
class Decisions:
    """The cuts one fracture step wants (parent cell numbering of the mesh).

    Attributes:
        cells: ``(m,)`` breaking cells.
        bits: ``(m,)`` the cut type bit mask each one gets.
        excess: ``(m,)`` Rankine excess (how far above threshold).
        initiation: ``(m,)`` True where the cut starts a new crack (needs budget).
        edge_ids: ``(p,)`` parent edges that need a new embedded node.
        edge_lam: ``(p,)`` fractions from the edge's lower vertex id.
        edge_cell: ``(p,)`` the cell proposing each node.
        edge_existing: ``(p,)`` True where the edge already had a node in the state
            the decision was made on (``edge_lam`` is then that node: ranks that hold
            the cell but not the cell that made the node get it this way).
        level: ``(m,)`` the excess over the threshold in units of
            ``tie_tolerance * threshold``, rounded to the nearest integer (the
            initiation order: equal levels are a tie, broken by global id); None
            where not computed.
    """

    cells: npt.NDArray[np.int64]
    bits: npt.NDArray[np.int64]
    excess: npt.NDArray[np.float64]
    initiation: npt.NDArray[np.bool_]
    edge_ids: npt.NDArray[np.int64]
    edge_lam: npt.NDArray[np.float64]
    edge_cell: npt.NDArray[np.int64]
    edge_existing: npt.NDArray[np.bool_]
    level: npt.NDArray[np.float64] | None = None

    def subset(self, keep: npt.NDArray[np.bool_]) -> Decisions:
        """The decisions of the cells where ``keep`` ``(m,)`` is True."""
        kc = self.cells[keep]
        ke = np.isin(self.edge_cell, kc)
        return Decisions(
            kc,
            self.bits[keep],
            self.excess[keep],
            self.initiation[keep],
            self.edge_ids[ke],
            self.edge_lam[ke],
            self.edge_cell[ke],
            self.edge_existing[ke],
            None if self.level is None else self.level[keep],
        )


def _which(mask: npt.NDArray[np.bool_], free: npt.NDArray[np.bool_]) -> str:
    """``"every cell"`` or ``"some cells"`` for a per-cell condition on the free cells."""
    return "every cell" if mask[free].all() else "some cells"


def _popcount(x: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    c = np.zeros_like(x)
    y = x.copy()
    while (y != 0).any():
        c += y & 1
        y >>= 1
    return c


class Fracture:
    """Brittle fracture with control (paper section 7).

    Args:
        parent: the parent mesh; per-cell options are in its cell numbering.
        tensile_threshold: positive; scalar, per cut number (first, second, third
            cut: later cuts usually need more) or ``(num_cells, max_cuts)``.
        compressive_threshold: positive magnitude, same forms; None: never.
        passes: stress smoothing passes (volume-weighted over face neighbours).
        beta0, beta1, beta2: scalar or ``(num_cells,)`` weights of the stress, the
            propagation bias ``p p^T`` and the grain bias ``g g^T``.
        grain: grain directions (rest space): ``(gdim,)``, ``(num_cells, gdim)``, a
            blended tensor ``(num_cells, gdim, gdim)`` used for ``g g^T`` as it is,
            or a :class:`~vnode_dolfinx.fracture.grain.GrainField`.
        grain_world: when the step gets deformation gradients, map the grain to the
            deformed body (``F^{-T} g``, :func:`~vnode_dolfinx.fracture.grain.world_grain`).
        bias_adjacency: whose cuts make ``p``: ``"crack"`` (cells sharing an edge
            with an embedded node) or ``"face"`` (face neighbours, as PhysBAM).
        min_quality: a candidate cut needs ``|n_cut . n| - penalty >= min_quality``.
        quad_penalty: subtracted from the quality of quad cuts.
        lam_clamp: new embedded nodes lie at fractions in ``[lam_clamp, 1 - lam_clamp]``.
        initiation_budget: how many new cracks may start over the whole run.
            ``"auto"`` (default): no limit over the run, but at most
            ``initiations_per_step`` (default 1) per step and none in a step where an
            existing crack extends; so a loaded body cracks where it is most stressed
            and grows that crack first, and an unloaded one stays whole. An
            integer: that many over the run (0: no crack ever starts; only
            cracks already in the state and prescored cells grow; warned). None:
            unlimited (with no ``initiations_per_step``, every cell above the
            threshold starts its own crack in the same step; warned).
        initiations_per_step: at most this many new cracks per fracture step (None:
            no cap; with ``initiation_budget="auto"`` the default is 1).
        max_rings_per_step: how many times one step re-runs the test after adding
            cuts, on the same smoothed stress, for the cells next to the new cuts
            (crack extension only; 1: one ring of cells per step). The bound on crack
            growth per step: at most this many rings of cells.
        tie_tolerance: relative width of the tie rule (docs/fracture.md): a cell
            breaks when its excess exceeds ``tie_tolerance * T``; excesses equal to
            within that are ordered by global id; eigenvalues and cut qualities closer
            than that are ties decided by fixed rules. Makes decisions robust to the
            round-off by which stresses assembled on different numbers of ranks
            differ (0: plain comparisons).
        initiation_cells: ``(num_cells,)`` bool region where cracks may start.
        seeds: ``(s, gdim)`` seed points; with ``seed_radii`` (scalar or ``(s,)``),
            cells whose centroid is within a radius may start a crack. Without
            ``initiation_cells`` and ``seeds``, every cell may (subject to the budget).
        initiation_regions: ``(num_cells,)`` integer region label of each cell (-1:
            none, no crack starts there); with ``region_budgets`` ``(r,)`` (or a
            scalar for every label), at most ``region_budgets[j]`` cracks start in
            region ``j`` over the run, on top of the global budget.
        seed_budget: with ``seeds``: each seed's ball is its own region with this
            budget (a cell in several balls belongs to the first seed).
        no_crack: ``(num_cells,)`` bool region that is never cut.
        prescore_phi: ``(num_vertices,)`` nodal level set; prescored cells crack
            along ``phi = 0``.
        prescored: ``(num_cells,)`` bool prescored cells; default where ``phi``
            changes sign.

    Raises:
        ValueError: naming the option, for a threshold that is not positive, a
            zero-length direction, an array of the wrong size, ...
    """

    def __init__(
        self,
        parent: ParentMesh,
        tensile_threshold,
        *,
        compressive_threshold=None,
        passes: int = 4,
        beta0=1.0,
        beta1=0.0,
        beta2=0.0,
        grain=None,
        grain_world: bool = True,
        bias_adjacency: str = "crack",
        min_quality: float = 0.5,
        quad_penalty: float = 0.05,
        lam_clamp: float = 0.05,
        initiation_budget: int | str | None = "auto",
        initiations_per_step: int | None = None,
        max_rings_per_step: int = 1,
        tie_tolerance: float = 1e-7,
        initiation_cells=None,
        seeds=None,
        seed_radii=None,
        initiation_regions=None,
        region_budgets=None,
        seed_budget: int | None = None,
        no_crack=None,
        prescore_phi=None,
        prescored=None,
    ):
        self.parent = parent
        nc, gdim = parent.num_cells, parent.gdim
        self.max_cuts = 3 if parent.k == 4 else 2
        self.tensile = per_cut_threshold("tensile_threshold", tensile_threshold, nc, self.max_cuts)
        self.compressive = per_cut_threshold(
            "compressive_threshold", compressive_threshold, nc, self.max_cuts, allow_none=True
        )
        if int(passes) != passes or passes < 0:
            raise ValueError(f"passes: must be a non-negative integer, got {passes!r}")
        self.passes = int(passes)
        self.beta0 = per_cell("beta0", beta0, nc)
        self.beta1 = per_cell("beta1", beta1, nc)
        self.beta2 = per_cell("beta2", beta2, nc)
        self.grain = _grain_tensor(grain, nc, gdim)
        self.grain_world = bool(grain_world)
        if bias_adjacency not in ("crack", "face"):
            raise ValueError(f"bias_adjacency: must be 'crack' or 'face', got {bias_adjacency!r}")
        self.bias_adjacency = bias_adjacency
        if not 0.0 <= min_quality <= 1.0:
            raise ValueError(f"min_quality: must lie in [0, 1], got {min_quality!r}")
        self.min_quality = float(min_quality)
        if not 0.0 <= quad_penalty < 1.0:
            raise ValueError(f"quad_penalty: must lie in [0, 1), got {quad_penalty!r}")
        self.quad_penalty = float(quad_penalty)
        if not 0.0 < lam_clamp < 0.5:
            raise ValueError(f"lam_clamp: must lie in (0, 0.5), got {lam_clamp!r}")
        self.lam_clamp = float(lam_clamp)
        auto = isinstance(initiation_budget, str) and initiation_budget == "auto"
        if (
            not auto
            and initiation_budget is not None
            and (
                isinstance(initiation_budget, str)
                or int(initiation_budget) != initiation_budget
                or initiation_budget < 0
            )
        ):
            raise ValueError(
                "initiation_budget: must be 'auto', a non-negative integer or None, "
                f"got {initiation_budget!r}"
            )
        if initiations_per_step is not None and (
            int(initiations_per_step) != initiations_per_step or initiations_per_step < 0
        ):
            raise ValueError(
                "initiations_per_step: must be a non-negative integer or None, "
                f"got {initiations_per_step!r}"
            )
        if int(max_rings_per_step) != max_rings_per_step or max_rings_per_step < 1:
            raise ValueError(
                f"max_rings_per_step: must be a positive integer, got {max_rings_per_step!r}"
            )
        if not (np.isfinite(tie_tolerance) and 0.0 <= tie_tolerance < 1e-2):
            raise ValueError(f"tie_tolerance: must lie in [0, 0.01), got {tie_tolerance!r}")
        self.initiation_budget = (
            None if auto or initiation_budget is None else int(initiation_budget)
        )
        if auto and initiations_per_step is None:
            initiations_per_step = 1
        self.initiations_per_step = (
            None if initiations_per_step is None else int(initiations_per_step)
        )
        self.auto_budget = auto
        self.max_rings_per_step = int(max_rings_per_step)
        self.tie_tolerance = float(tie_tolerance)
        self.initiations_used = 0
        self.no_crack = self._mask("no_crack", no_crack)
        cen = parent.x[parent.cells].mean(axis=1)
        eligible = None
        if initiation_cells is not None:
            eligible = self._mask("initiation_cells", initiation_cells)
        if seeds is not None:
            s = np.asarray(seeds, dtype=np.float64)
            if s.ndim != 2 or s.shape[1] != gdim:
                raise ValueError(f"seeds: must have shape (s, {gdim}), got {s.shape}")
            if seed_radii is None:
                raise ValueError("seed_radii: required with seeds")
            r = np.asarray(seed_radii, dtype=np.float64)
            r = np.full(len(s), float(r)) if r.ndim == 0 else r
            if r.shape != (len(s),) or not (r > 0).all():
                raise ValueError(f"seed_radii: must be positive, scalar or ({len(s)},)")
            inball = np.linalg.norm(cen[:, None, :] - s[None], axis=2) <= r[None]
            near = inball.any(axis=1)
            eligible = near if eligible is None else (eligible | near)
        elif seed_radii is not None:
            raise ValueError("seed_radii: given without seeds")
        self.eligible = np.ones(nc, dtype=bool) if eligible is None else eligible
        self.region = None
        self.region_budget = None
        self._region_scalar = None
        if seed_budget is not None:
            if seeds is None:
                raise ValueError("seed_budget: given without seeds")
            if initiation_regions is not None:
                raise ValueError(
                    "seed_budget: give either seed_budget or initiation_regions, not both"
                )
            initiation_regions = np.where(near, np.argmax(inball, axis=1), -1)
            region_budgets = np.full(len(s), seed_budget)
        if initiation_regions is not None:
            self.region, self.region_budget = _regions(initiation_regions, region_budgets, nc)
            if self.region_budget.ndim == 0:  # the same budget for every label
                self._region_scalar = int(self.region_budget)
                self.region_budget = np.full(
                    int(self.region.max()) + 1 if nc else 0, self._region_scalar
                )
            self.eligible = self.eligible & (self.region >= 0)
        elif region_budgets is not None:
            raise ValueError("region_budgets: given without initiation_regions")
        self.region_used = (
            None
            if self.region_budget is None
            else np.zeros(self.region_budget.size, dtype=np.int64)
        )
        self.phi = None
        self.prescored = np.zeros(nc, dtype=bool)
        if prescore_phi is not None:
            phi = np.asarray(prescore_phi, dtype=np.float64)
            if phi.shape != (parent.num_vertices,) or not np.isfinite(phi).all():
                raise ValueError(
                    f"prescore_phi: must be finite with shape "
                    f"({parent.num_vertices},) (one value per parent vertex), "
                    f"got {phi.shape}"
                )
            self.phi = phi
            pv = phi[parent.cells]
            self.prescored = (
                (pv > 0).any(axis=1) & (pv <= 0).any(axis=1)
                if prescored is None
                else self._mask("prescored", prescored)
            )
        elif prescored is not None:
            raise ValueError("prescored: given without prescore_phi")
        self._adj = face_adjacency(parent)
        self.warnings = self._meaningless_options()
        if world_rank() == 0:
            for text in self.warnings:
                _log.warning(text)

    def _meaningless_options(self) -> list[str]:
        """Messages for options that make fracture impossible or unconditional (on the
        cells of this parent mesh; logged as warnings on rank 0 by the constructor)."""
        free = ~self.no_crack
        first = self.tensile[:, 0]
        out = []
        if not free.any():
            out.append("no_crack covers every cell: nothing can fracture")
            return out
        stressless = (self.beta0 <= 0) & free
        if stressless.all() or stressless[free].all():
            out.append(
                "beta0 <= 0 in every cell: the stress does not drive fracture (only the "
                "biases beta1, beta2 do)"
            )
        if ((self.beta1 >= first) & free).any():
            out.append(
                "beta1 >= tensile_threshold (first cut) in "
                f"{_which(self.beta1 >= first, free)}: the propagation bias alone breaks "
                "every uncut cell next to a crack, so a crack runs through even an "
                "unloaded body"
            )
        if self.initiation_budget == 0 or self.initiations_per_step == 0:
            name = "initiation_budget" if self.initiation_budget == 0 else "initiations_per_step"
            out.append(
                f"{name}=0: no crack can start; only cracks already in the cut state"
                + (" and the prescored cells" if self.prescored.any() else "")
                + " can grow (initiation_budget='auto' lets a loaded body crack)"
            )
        elif self.initiation_budget is None and self.initiations_per_step is None:
            out.append(
                "initiation_budget=None without initiations_per_step: every cell above "
                "the threshold starts its own crack in the same step (a uniformly loaded "
                "body breaks everywhere at once); give initiations_per_step or use "
                "initiation_budget='auto'"
            )
        if self.grain is not None:
            gmax = np.linalg.eigvalsh(0.5 * (self.grain + np.swapaxes(self.grain, 1, 2)))[:, -1]
            breaks = self.beta2 * gmax >= first
            if (breaks & free).any():
                out.append(
                    f"beta2 >= tensile_threshold (first cut) in {_which(breaks, free)}: the "
                    "grain bias alone breaks those cells, even in an unloaded body"
                )
        return out

    def _mask(self, name, value) -> npt.NDArray[np.bool_]:
        if value is None:
            return np.zeros(self.parent.num_cells, dtype=bool)
        a = np.asarray(value)
        if a.shape != (self.parent.num_cells,):
            raise ValueError(
                f"{name}: must have shape ({self.parent.num_cells},) (one "
                f"value per cell), got {a.shape}"
            )
        return a.astype(bool)

    # ------------------------------------------------------------ criterion
    def check_state(self, state: CutState) -> None:
        if state.parent is not self.parent:
            raise ValueError("state: belongs to a different parent mesh than this Fracture")

    def biased(
        self,
        state: CutState,
        sigma_s: npt.NDArray[np.float64],
        deformation_gradient: npt.NDArray[np.float64] | None = None,
    ) -> npt.NDArray[np.float64]:
        """``(num_cells, d, d)`` the biased tensor ``beta0 s + beta1 p p^T + beta2 G``
        (``G = g g^T`` or the blended grain tensor, mapped by ``F^{-T} . F^{-1}`` when
        ``deformation_gradient`` ``(num_cells, d, d)`` is given and ``grain_world``)."""
        S = self.beta0[:, None, None] * sigma_s
        if (self.beta1 != 0).any():
            p = propagation_direction(state, self.bias_adjacency)
            S = S + self.beta1[:, None, None] * p[:, :, None] * p[:, None, :]
        if self.grain is not None and (self.beta2 != 0).any():
            G = self.grain
            if deformation_gradient is not None and self.grain_world:
                G = world_grain(G, deformation_gradient)
            S = S + self.beta2[:, None, None] * G
        return S

    def evaluate(
        self,
        state: CutState,
        sigma_s: npt.NDArray[np.float64],
        active: npt.NDArray[np.bool_] | None = None,
        deformation_gradient: npt.NDArray[np.float64] | None = None,
        initiate: bool = True,
    ) -> Decisions:
        """Decisions of every breaking cell (before the initiation budget).

        Args:
            state: the cut state before the step.
            sigma_s: ``(num_cells, d, d)`` smoothed stress.
            active: ``(num_cells,)`` cells to decide for (default all).
            deformation_gradient: ``(num_cells, d, d)`` per cell, for the grain in
                world space (optional).
            initiate: False: only cuts that extend a crack (later rings of a step).
        """
        parent = self.parent
        tab = parent.tables
        nc = parent.num_cells
        S = self.biased(state, sigma_s, deformation_gradient)
        ncut = np.minimum(_popcount(state.mask), self.max_cuts - 1)
        rows = np.arange(nc)
        thr = self.tensile[rows, ncut]
        tol = self.tie_tolerance
        full = _popcount(state.mask) >= self.max_cuts
        test = ~self.no_crack & ~full
        if active is not None:
            test &= active
        # Gershgorin: lambda_max <= max_i (S_ii + sum_j!=i |S_ij|), lambda_min >= ...;
        # cells whose bounds stay at or below the thresholds cannot break (exact)
        Sd = np.einsum("nii->ni", S)
        off = np.abs(S).sum(axis=2) - np.abs(Sd)
        may = (Sd + off).max(axis=1) - thr > tol * thr
        if self.compressive is not None:
            may |= (off - Sd).max(axis=1) - self.compressive[rows, ncut] > 0
        test &= may
        idx = np.flatnonzero(test)  # only these cells need the eigen decomposition
        comp = None if self.compressive is None else self.compressive[idx, ncut[idx]]
        excess = np.full(nc, -np.inf)
        normal = np.zeros((nc, parent.gdim))
        excess[idx], normal[idx] = rankine(S[idx], thr[idx], comp, tol)
        qtol = 10.0 * tol  # qualities and edge fractions: geometric ties
        if parent.is_shell:  # project the normal onto the triangle's plane
            xv = parent.x[parent.cells]
            tn = np.cross(xv[:, 1] - xv[:, 0], xv[:, 2] - xv[:, 0])
            tn /= np.linalg.norm(tn, axis=1)[:, None]
            normal = normal - np.einsum("ij,ij->i", normal, tn)[:, None] * tn
            ln = np.linalg.norm(normal, axis=1)
            normal = normal / np.where(ln > 0, ln, 1.0)[:, None]
        brk = (excess > tol * thr) & test
        cells = np.flatnonzero(brk)
        m = len(cells)
        n = normal[cells]
        lamL = local_lam(state, cells)  # (m, n_le) from local vertex le[:,0]
        has = ~np.isnan(lamL)
        le = tab.local_edges
        xv = parent.x[parent.cells[cells]]
        xa, xb = xv[:, le[:, 0]], xv[:, le[:, 1]]
        order = bit_edge_order(tab)
        mask0, void0 = state.mask[cells], state.void[cells]
        best_q = np.full(m, -np.inf)
        best_bit = np.full(m, -1)
        best_ext = np.zeros(m, dtype=bool)
        best_lam = np.full((m, len(le)), np.nan)
        cen = xv.mean(axis=1)
        P0 = edge_points(parent, cells, np.nan_to_num(lamL))
        for b in range(tab.n_cut_types):
            E = order[b]
            valid = ((mask0 >> b) & 1 == 0) & tab.allowed[mask0 | (1 << b), void0]
            hb = has[:, E]
            ext = hb.any(axis=1)
            Pn = P0[:, E]
            cnt = hb.sum(axis=1)
            anchor = np.where(
                (cnt > 0)[:, None],
                (Pn * hb[:, :, None]).sum(axis=1) / np.maximum(cnt, 1)[:, None],
                cen,
            )
            den = np.einsum("mjd,md->mj", xb[:, E] - xa[:, E], n)
            num = np.einsum("mjd,md->mj", anchor[:, None, :] - xa[:, E], n)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = num / den
            t = np.nan_to_num(t, nan=-1.0)
            # the plane must really cross every edge that gets a new node
            crosses = (hb | ((t >= -qtol) & (t <= 1 + qtol))).all(axis=1)
            t = np.where(hb, lamL[:, E], np.clip(t, self.lam_clamp, 1 - self.lam_clamp))
            P = (1 - t[:, :, None]) * xa[:, E] + t[:, :, None] * xb[:, E]
            nb = normals_from_points(parent, cells, b, P)
            q = np.abs(np.einsum("md,md->m", nb, n)) - (self.quad_penalty if b >= tab.k else 0)
            ok = valid & crosses & (q >= self.min_quality - qtol)
            # extending candidates beat initiating ones; then the best quality (a
            # later cut type must beat it by more than qtol: ties keep the lower bit)
            score = q + 10.0 * ext
            better = ok & (score > np.where(best_ext, best_q + 10.0, best_q) + qtol)
            best_q[better], best_bit[better], best_ext[better] = q[better], b, ext[better]
            lamfull = np.full((m, len(le)), np.nan)
            lamfull[:, E] = t
            best_lam[better] = lamfull[better]
        pre = self.prescored[cells]
        if self.phi is not None and pre.any():
            pc = cells[pre]
            pv = self.phi[parent.cells[pc]]
            side = ((pv > 0) * (1 << np.arange(tab.k))).sum(axis=1)
            bits = tab.sign_cut[side]
            b_idx = np.zeros(len(pc), dtype=np.int64)
            nz = bits > 0
            b_idx[nz] = np.log2(bits[nz]).astype(np.int64)
            valid = nz & ((mask0[pre] & bits) == 0) & tab.allowed[mask0[pre] | bits, void0[pre]]
            pa, pb = pv[:, le[:, 0]], pv[:, le[:, 1]]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.clip(
                    np.nan_to_num(pa / (pa - pb), nan=0.5), self.lam_clamp, 1 - self.lam_clamp
                )
            need = ((tab.cut_edges[b_idx][:, None] >> np.arange(len(le))) & 1 == 1) & nz[:, None]
            t = np.where(need, np.where(has[pre], lamL[pre], t), np.nan)
            ext = (has[pre] & need).any(axis=1)
            best_bit[pre] = np.where(valid, b_idx, -1)
            best_ext[pre] = ext
            best_lam[pre] = t
        keep = best_bit >= 0
        init = ~best_ext
        keep &= ~init | (self.eligible[cells] & initiate)
        cells, bits = cells[keep], (1 << best_bit[keep]).astype(np.int64)
        lamk, hk = best_lam[keep], has[keep]
        used = ~np.isnan(lamk)
        r, j = np.nonzero(used)
        cv = parent.cells[cells]
        flip = cv[r, le[j, 0]] > cv[r, le[j, 1]]
        lam_g = np.where(flip, 1 - lamk[r, j], lamk[r, j])
        ratio = excess[cells] / thr[cells]
        level = np.rint(ratio / tol) if tol > 0 else ratio
        return Decisions(
            cells=cells,
            bits=bits,
            excess=excess[cells],
            initiation=init[keep],
            edge_ids=parent.cell_edges[cells[r], j].astype(np.int64),
            edge_lam=lam_g,
            edge_cell=cells[r],
            edge_existing=hk[r, j],
            level=level,
        )

    def select_initiations(
        self,
        excess: npt.NDArray[np.float64],
        key: npt.NDArray[np.int64],
        region: npt.NDArray[np.int64] | None = None,
    ) -> npt.NDArray[np.bool_]:
        """Which initiation candidates get budget: the largest ``excess`` first (pass
        :attr:`Decisions.level`, the excess quantised by the tie rule), ties by
        ``key``, while their region's budget (``region`` ``(m,)`` labels, with
        ``initiation_regions``), the global budget and the per-step cap
        (``initiations_per_step``) last; updates :attr:`initiations_used` and
        :attr:`region_used`. Same inputs give the same answer on every rank."""
        m = len(excess)
        o = np.lexsort((key, -excess))
        ok = np.ones(m, dtype=bool)
        if self.region_budget is not None and m:
            lab = np.asarray(region, dtype=np.int64)[o]
            # rank of each candidate within its region, in the global order
            oo = np.argsort(lab, kind="stable")
            ls = lab[oo]
            start = np.r_[0, np.flatnonzero(ls[1:] != ls[:-1]) + 1]
            rank = np.empty(m, dtype=np.int64)
            rank[oo] = np.arange(m) - np.repeat(start, np.diff(np.r_[start, m]))
            self._grow_regions(int(lab.max()) + 1)
            left_r = self.region_budget - self.region_used
            ok = rank < left_r[lab]
        sel = o[ok]
        left = self.initiations_left()
        if left is not None:
            sel = sel[:left]
        take = np.zeros(m, dtype=bool)
        take[sel] = True
        self.initiations_used += int(take.sum())
        if self.region_budget is not None and m:
            np.add.at(self.region_used, np.asarray(region, dtype=np.int64)[take], 1)
        return take

    def may_break(self, sigma_cells: npt.NDArray[np.float64], rows=None) -> bool:
        """False when no cell can reach its threshold this step, by an exact bound.

        Smoothing takes convex combinations of cell stresses, and the Gershgorin
        bound ``g(s) = max_i sum_j |s_ij|`` on the spectral radius is convex, so every
        smoothed stress has spectral radius at most ``max_c g(sigma_c)``; the biases
        add at most ``|beta1|`` and ``|beta2| lambda_max(G)``. If that bound stays at
        or below every threshold (``(1 + tie_tolerance) T``), nothing breaks. Not
        collective: under MPI combine the ranks' answers with a logical or.

        Args:
            sigma_cells: ``(num_cells, d, d)`` Cauchy stress per parent cell.
            rows: ``(r,)`` the rows to bound (default all; under MPI the owned ones).
        """
        s = sigma_cells if rows is None else sigma_cells[rows]
        g = float(np.abs(s).sum(axis=2).max()) if len(s) else 0.0
        bound = float(np.abs(self.beta0).max(initial=0.0)) * g
        bound += float(np.abs(self.beta1).max(initial=0.0))
        if self.grain is not None:
            gl = np.abs(np.linalg.eigvalsh(0.5 * (self.grain + np.swapaxes(self.grain, 1, 2))))
            bound += float(np.abs(self.beta2).max(initial=0.0) * gl.max(initial=0.0))
        low = float(self.tensile.min(initial=np.inf)) * (1.0 + self.tie_tolerance)
        if self.compressive is not None:
            low = min(low, float(self.compressive.min(initial=np.inf)))
        return bool(bound > low)

    def initiations_left(self) -> int | None:
        """How many cracks may start in this step (global budget left, capped by
        ``initiations_per_step``); None: no limit."""
        left = None
        if self.initiation_budget is not None:
            left = max(self.initiation_budget - self.initiations_used, 0)
        if self.initiations_per_step is not None:
            cap = self.initiations_per_step
            left = cap if left is None else min(left, cap)
        return left

    def front(self, before: CutState, after: CutState) -> npt.NDArray[np.bool_]:
        """``(num_cells,)`` cells whose test may change after ``before`` became
        ``after`` on the same stress: cells with an edge that got a new node, and
        face neighbours of newly cut cells (their propagation bias changed)."""
        parent = self.parent
        new_node = after.has_node & ~before.has_node
        out = new_node[parent.cell_edges].any(axis=1)
        newly = (after.mask != before.mask).astype(np.float64)
        out |= (self._adj @ newly) > 0
        return out

    @staticmethod
    def apply(
        state: CutState,
        dec: Decisions,
        key: npt.NDArray[np.int64] | None = None,
        edge_key: npt.NDArray[np.int64] | None = None,
    ) -> CutState:
        """``state`` with the decided cuts.

        An edge's existing node is kept; a new node proposed for one edge by several
        cells comes from the cell with the smallest key: ``edge_key`` ``(p,)`` per
        proposal if given, else ``key[edge_cell]`` (default the cell id)."""
        if len(dec.cells) == 0:
            return state
        if edge_key is not None:
            k = np.asarray(edge_key, dtype=np.int64)
        else:
            k = dec.edge_cell if key is None else np.asarray(key)[dec.edge_cell]
        k = np.where(dec.edge_existing, -1, k)  # an existing node wins
        o = np.lexsort((k, dec.edge_ids))
        e = dec.edge_ids[o]
        first = np.r_[True, e[1:] != e[:-1]] if len(e) else np.zeros(0, dtype=bool)
        return state.with_cuts(
            dec.cells, dec.bits, e[first], dec.edge_lam[o][first], on_conflict="skip"
        )

    def step(
        self,
        state: CutState,
        sigma_cells: npt.ArrayLike,
        key: npt.ArrayLike | None = None,
        deformation_gradient: npt.ArrayLike | None = None,
    ) -> CutState:
        """One fracture step: the test, then up to ``max_rings_per_step - 1`` more
        rings of crack extension on the same smoothed stress.

        Args:
            state: the cut state (of :attr:`parent`).
            sigma_cells: ``(num_cells, d, d)`` Cauchy stress per parent cell.
            key: ``(num_cells,)`` tie-break keys (global ids); default the cell ids.
            deformation_gradient: ``(num_cells, d, d)`` per parent cell (optional; maps
                the grain to the deformed body).

        Returns:
            The new state; ``state`` itself when nothing breaks (no rebuild needed).
        """
        self.check_state(state)
        s = np.asarray(sigma_cells, dtype=np.float64)
        nc, d = self.parent.num_cells, self.parent.gdim
        if s.shape != (nc, d, d):
            raise ValueError(f"sigma_cells: must have shape ({nc}, {d}, {d}), got {s.shape}")
        F = self.check_deformation_gradient(deformation_gradient)
        kk = np.arange(nc) if key is None else np.asarray(key, dtype=np.int64)
        if not self.may_break(s):
            return state
        ss = smooth_stress(self.parent, s, self.passes, key=kk)
        new, active = state, None
        cut_now = np.zeros(nc, dtype=bool)
        for ring in range(self.max_rings_per_step):
            dec = self.evaluate(new, ss, active=active, deformation_gradient=F, initiate=ring == 0)
            if ring == 0:
                dec = self._budget(dec, kk)
            if len(dec.cells) == 0:
                break
            nxt = self.apply(new, dec, kk)
            cut_now[dec.cells] = True
            active = self.front(new, nxt) & ~cut_now
            new = nxt
        return new

    def _grow_regions(self, n: int) -> None:
        """A scalar region budget also covers labels that only other ranks' cells have."""
        if n > self.region_used.size:
            if self._region_scalar is None:
                raise ValueError(f"initiation_regions: label {n - 1} has no budget")
            self.region_budget = np.r_[
                self.region_budget, np.full(n - self.region_used.size, self._region_scalar)
            ]
            self.region_used = np.r_[
                self.region_used, np.zeros(n - self.region_used.size, dtype=np.int64)
            ]

    def check_deformation_gradient(self, F) -> npt.NDArray[np.float64] | None:
        """``F`` as ``(num_cells, d, d)`` floats (None passes), or ValueError."""
        if F is None:
            return None
        nc, d = self.parent.num_cells, self.parent.gdim
        F = np.asarray(F, dtype=np.float64)
        if F.shape != (nc, d, d) or not np.isfinite(F).all():
            raise ValueError(
                f"deformation_gradient: must be finite with shape ({nc}, {d}, {d}), got {F.shape}"
            )
        return F

    def _budget(self, dec: Decisions, key) -> Decisions:
        if self.auto_budget and (~dec.initiation).any():  # a crack grows: no new one
            return dec.subset(~dec.initiation)
        ini = np.flatnonzero(dec.initiation)
        reg = None if self.region is None else self.region[dec.cells[ini]]
        take = self.select_initiations(dec.level[ini], key[dec.cells[ini]], reg)
        keep = ~dec.initiation
        keep[ini[take]] = True
        return dec.subset(keep)
