"""Cracked plates under remote tension: the geometry and the case of one K computation.

:class:`CrackedPlate` (a rectangle with one straight edge or interior crack,
:func:`edge_crack`, :func:`interior_crack`), the handbook K of the cases it covers
(:func:`reference_K`) and :class:`SifCase`, everything one computation depends on,
validated by :func:`check_case`. Pure NumPy; see :mod:`~vnode_dolfinx.study.plates`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from .enrich import check_enrich
from .sif import center_crack_F, sent_F

__all__ = [
    "CrackedPlate",
    "MESHES",
    "METHODS",
    "PLACEMENTS",
    "SifCase",
    "auto_radius",
    "check_case",
    "edge_crack",
    "interior_crack",
    "reference_K",
]

Array = npt.NDArray[np.float64]


METHODS = ("embedded", "conforming")
MESHES = ("structured", "unstructured")
PLACEMENTS = ("mesh", "inside", "snap")


@dataclass(frozen=True)
class CrackedPlate:
    """A rectangular plate ``[0, width] x [0, height]`` with one straight crack.

    Attributes:
        width, height: plate size [m].
        p0: ``(2,)`` the mouth (edge crack, on the boundary) or the first tip.
        p1: ``(2,)`` the (second) tip.
        edge: True for an edge crack (``p0`` on the boundary, one tip).
    """

    width: float
    height: float
    p0: tuple[float, float]
    p1: tuple[float, float]
    edge: bool

    @property
    def length(self) -> float:
        return float(np.hypot(self.p1[0] - self.p0[0], self.p1[1] - self.p0[1]))

    @property
    def direction(self) -> Array:
        """``(2,)`` unit vector from ``p0`` to ``p1``."""
        d = np.subtract(self.p1, self.p0).astype(np.float64)
        return d / np.linalg.norm(d)

    @property
    def normal(self) -> Array:
        """``(2,)`` unit normal of the crack line (``direction`` turned by +90 deg)."""
        d = self.direction
        return np.array([-d[1], d[0]])

    def tips(self) -> list[tuple[Array, Array]]:
        """``[(tip (2,), growth direction (2,)), ...]``: one tip for an edge crack,
        two for an interior crack (``p0`` first)."""
        d = self.direction
        out = [] if self.edge else [(np.asarray(self.p0, dtype=np.float64), -d)]
        return out + [(np.asarray(self.p1, dtype=np.float64), d)]

    def as_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "p0": list(self.p0),
            "p1": list(self.p1),
            "edge": self.edge,
            "length": self.length,
        }


def edge_crack(
    width: float, height: float, length: float, angle: float = 0.0, mouth: float | None = None
) -> CrackedPlate:
    """An edge crack from the left side ``x = 0``.

    Args:
        width, height: plate size.
        length: crack length ``a``.
        angle: angle of the crack to the x axis [degrees], in (-90, 90).
        mouth: height of the mouth on the left side (default ``height / 2``).
    """
    y0 = 0.5 * height if mouth is None else float(mouth)
    t = np.deg2rad(angle)
    p1 = (float(length * np.cos(t)), float(y0 + length * np.sin(t)))
    return CrackedPlate(float(width), float(height), (0.0, y0), p1, True)


def interior_crack(width: float, height: float, p0, p1) -> CrackedPlate:
    """An interior crack between two points (both tips inside the plate)."""
    p0 = tuple(float(v) for v in np.asarray(p0, dtype=np.float64).ravel())
    p1 = tuple(float(v) for v in np.asarray(p1, dtype=np.float64).ravel())
    return CrackedPlate(float(width), float(height), p0, p1, False)


def reference_K(plate: CrackedPlate, sigma: float) -> dict | None:
    """Handbook K_I (REFERENCE.md section 5) when the plate is a case it covers.

    A horizontal edge crack at mid-height is the single edge notch tension strip
    (Tada, and the Brown-Srawley polynomial for a/W <= 0.6); a horizontal interior
    crack centred in the plate is the centre crack (Tada/Feddersen). Both assume a
    long strip (the plates here use ``H >= 2W`` for them).

    Returns:
        ``{"K_I": ..., "formula": ..., "alt": {...}}`` or None.
    """
    W, H = plate.width, plate.height
    horiz = abs(plate.p1[1] - plate.p0[1]) <= 1e-12 * W
    mid = abs(plate.p0[1] - 0.5 * H) <= 1e-12 * H
    if plate.edge and horiz and mid:
        a = plate.length
        r = a / W
        out = {
            "K_I": float(sigma * np.sqrt(np.pi * a) * sent_F(r, "tada")),
            "formula": "SENT, Tada",
            "a_over_W": r,
        }
        if r <= 0.6:
            out["alt"] = {
                "K_I": float(sigma * np.sqrt(np.pi * a) * sent_F(r, "brown_srawley")),
                "formula": "SENT, Brown-Srawley",
            }
        return out
    centred = abs(plate.p0[0] + plate.p1[0] - W) <= 1e-12 * W
    if not plate.edge and horiz and mid and centred:
        a = 0.5 * plate.length
        return {
            "K_I": float(sigma * np.sqrt(np.pi * a) * center_crack_F(2 * a / W)),
            "formula": "centre crack, Tada/Feddersen",
            "two_a_over_W": 2 * a / W,
        }
    return None


# --------------------------------------------------------------------- case
@dataclass(frozen=True)
class SifCase:
    """Everything one K computation depends on.

    Attributes:
        plate: the cracked plate.
        E, nu: Young's modulus [Pa] and Poisson's ratio.
        sigma: remote tension on the top and bottom sides [Pa].
        plane_stress: plane stress instead of plane strain.
        h: background (or conforming) mesh size [m].
        mesh: ``"structured"`` or ``"unstructured"`` (gmsh).
        method: ``"embedded"`` or ``"conforming"``.
        tip_placement: ``"mesh"``, ``"inside"`` or ``"snap"`` (embedded only; see the
            module docstring).
        radius: outer radius of the integration disc (default: half the distance
            from the tip to the outer boundary or to the other tip).
        inner: ``q`` is 1 inside ``inner * radius``.
        seed: gmsh random seed.
        extra_tips: further tip positions along the crack line (as distances from
            ``p0``) at which the mesh must also place a tip (compliance check).
        refine: mesh grading towards the tips: the cell size is ``h / refine`` at a
            tip and grows by ``growth`` per cell up to ``h`` (1: a uniform mesh).
            The same grading for both methods and both mesh kinds.
        growth: growth factor of the graded cell size, > 1.
        enrich: crack-tip enrichment of the solve (:mod:`~vnode_dolfinx.study.enrich`):
            ``"none"``, ``"tip"`` (the nodes of the cells holding each tip) or a
            radius ``r_e`` [m] (also every node within ``r_e`` of a tip).
    """

    plate: CrackedPlate
    E: float = 1.0
    nu: float = 0.3
    sigma: float = 1.0
    plane_stress: bool = False
    h: float = 0.025
    mesh: str = "structured"
    method: str = "embedded"
    tip_placement: str = "mesh"
    radius: float | None = None
    inner: float = 0.3
    seed: int = 0
    extra_tips: tuple[float, ...] = ()
    refine: float = 1.0
    growth: float = 1.2
    enrich: str | float = "none"

    @property
    def tip_h(self) -> float:
        """Cell size at the tips, ``h / refine``."""
        return self.h / self.refine

    def as_dict(self) -> dict:
        d = asdict(self)
        d["plate"] = self.plate.as_dict()
        return d


def check_case(case: SifCase) -> None:
    """Validate a case before anything is built (rank-local, deterministic).

    Raises:
        ValueError: naming the bad input (crack outside the plate, tip on the
            boundary, zero length, non-positive modulus, ...).
    """
    p = case.plate
    W, H = p.width, p.height
    if not (np.isfinite(W) and np.isfinite(H) and W > 0 and H > 0):
        raise ValueError(f"plate width and height must be positive, got {W!r} x {H!r}")
    if not (np.isfinite(case.E) and case.E > 0):
        raise ValueError(f"Young's modulus E must be positive, got {case.E!r}")
    if not (-1.0 < case.nu < 0.5):
        raise ValueError(f"Poisson's ratio nu must lie in (-1, 0.5), got {case.nu!r}")
    if not np.isfinite(case.sigma):
        raise ValueError(f"the remote tension must be finite, got {case.sigma!r}")
    if not (np.isfinite(case.h) and 0 < case.h <= 0.5 * min(W, H)):
        raise ValueError(f"mesh size h must lie in (0, {0.5 * min(W, H):g}], got {case.h!r}")
    if not (np.isfinite(case.refine) and case.refine >= 1):
        raise ValueError(f"refine must be a number >= 1, got {case.refine!r}")
    if not (np.isfinite(case.growth) and 1 < case.growth <= 3):
        raise ValueError(f"growth must lie in (1, 3], got {case.growth!r}")
    if case.method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {case.method!r}")
    if case.mesh not in MESHES:
        raise ValueError(f"mesh must be one of {MESHES}, got {case.mesh!r}")
    if case.tip_placement not in PLACEMENTS:
        raise ValueError(f"tip_placement must be one of {PLACEMENTS}, got {case.tip_placement!r}")
    if not (0 <= case.inner < 1):
        raise ValueError(f"inner must lie in [0, 1), got {case.inner!r}")
    pts = np.array([p.p0, p.p1], dtype=np.float64)
    if not np.isfinite(pts).all():
        raise ValueError(f"crack end points must be finite, got {p.p0} and {p.p1}")
    tol = 1e-9 * max(W, H)
    if p.length <= tol:
        raise ValueError(f"the crack has zero length (end points {p.p0} and {p.p1})")

    def where(q):
        inside = (q[0] > tol) and (q[0] < W - tol) and (q[1] > tol) and (q[1] < H - tol)
        outside = (q[0] < -tol) or (q[0] > W + tol) or (q[1] < -tol) or (q[1] > H + tol)
        return "inside" if inside else ("outside" if outside else "boundary")

    box = f"the plate [0, {W:g}] x [0, {H:g}]"
    if p.edge:
        if abs(p.p0[0]) > tol or not (tol < p.p0[1] < H - tol):
            raise ValueError(
                f"an edge crack's mouth must lie inside the left side x = 0 of {box}, got {p.p0}"
            )
        if p.direction[0] <= 1e-12:
            raise ValueError("an edge crack must point into the plate (angle in (-90, 90) degrees)")
    tips = [p.p1] if p.edge else [p.p0, p.p1]
    for q in tips:
        w = where(q)
        if w == "outside":
            raise ValueError(f"crack tip {tuple(q)} lies outside {box}")
        if w == "boundary":
            raise ValueError(
                f"crack tip {tuple(q)} lies on the boundary of {box}; a tip "
                "must be inside the plate"
            )
    if case.method == "conforming" and case.mesh == "structured":
        d = p.direction
        if min(abs(d[0]), abs(d[1])) > 1e-12:
            raise ValueError(
                "a conforming structured mesh needs a crack along x or y; use "
                "mesh='unstructured' for an inclined crack"
            )
    if case.radius is not None and not (np.isfinite(case.radius) and case.radius > 0):
        raise ValueError(f"the domain radius must be positive, got {case.radius!r}")
    for r in tips:
        R = auto_radius(p, np.asarray(r, dtype=np.float64))
        check_enrich(case.enrich, R, None if p.edge else 0.5 * p.length)
        if case.radius is not None and case.radius > 2 * R * (1 + 1e-12):
            raise ValueError(
                f"the domain radius {case.radius:g} at tip {tuple(r)} reaches "
                f"the plate boundary or the other tip (at most {2 * R:g})"
            )


def auto_radius(p: CrackedPlate, tip: Array) -> float:
    """Half the distance from a tip to the outer boundary and to the other tip."""
    W, H = p.width, p.height
    d = min(tip[0], W - tip[0], tip[1], H - tip[1])
    if not p.edge:
        d = min(d, p.length)
    return 0.5 * d
