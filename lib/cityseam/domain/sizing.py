"""The CFD domain: sizing by the urban-CFD guidelines, the flat edge ring, and closing the surface.

Stage: ... -> stitch -> **domain** -> volume mesh -> export.

* :func:`size_domain` sizes a rectangle aligned with the wind (or a round domain) from the tallest
  building H: COST Action 732 (Franke et al. 2007: inlet 5H, lateral 5H, top 5H above the tallest
  building, outlet 15H), AIJ (Tominaga et al. 2008: outlet at least 10H) or manual multiples of H.
  The blockage ratio (frontal area of the buildings projected on the inlet plane / inlet area) is
  computed and, above ``max_blockage``, the lateral and top distances are grown until it is met.
* :func:`ease_ground` blends the terrain heights into a flat ring of width ``flat_margin`` at the
  domain edge so that inflow and outflow boundaries are flat.
* :func:`close_domain` adds side walls and a top, meshed to conform with the terrain's outer edge,
  names the patches and verifies the closed boundary (watertight, outward oriented) before meshing.

Frame: local metres, x east, y north, z up. ``wind_from`` is degrees clockwise from north, the
direction the wind comes from (meteorological convention): 270 = westerly wind blowing towards +x.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.geometry import (boundary_edges, is_consistently_oriented, is_watertight, ring_area,
                       signed_volume, triangle_areas)
from cityseam.core.model import Building, CitySeamError, Surface
from cityseam.core.tolerances import Tolerances

GUIDELINES = {
    # multiples of H: inlet, outlet, lateral, top (above the tallest building)
    "cost732": {"inlet": 5.0, "outlet": 15.0, "lateral": 5.0, "top": 5.0},
    "aij": {"inlet": 5.0, "outlet": 10.0, "lateral": 5.0, "top": 5.0},
}
ROUND_SIDES = 128
WALL_PATCHES = ("terrain", "buildings")

# the boundary condition family of each patch: wall (no-slip, rough wall functions), patch (inflow /
# outflow), symmetry (slip: lateral and top boundaries of a rectangular domain)
PATCH_TYPES = {"terrain": "wall", "buildings": "wall", "inlet": "patch", "outlet": "patch",
               "side_left": "symmetry", "side_right": "symmetry", "top": "symmetry", "sides": "patch"}


def patch_type(name: str) -> str:
    """"wall", "patch" or "symmetry" for a patch name (building_<bid> patches are walls)."""
    if name.startswith("building_"):
        return "wall"
    return PATCH_TYPES.get(name, "wall")


def wind_vectors(wind_from: float) -> tuple[np.ndarray, np.ndarray]:
    """(w, n): unit flow direction (where the wind blows to) and its left normal, both (2,)."""
    t = math.radians(wind_from)
    w = -np.array([math.sin(t), math.cos(t)])
    n = np.array([-w[1], w[0]])
    return w, n


@dataclass
class DomainSpec:
    """A sized CFD domain.

    boundary: (k,2) counter-clockwise polygon, local frame (m); rectangle corners or a 128-gon.
    edge_patch: per boundary edge i (vertex i -> i+1) its patch name.
    H: tallest building height (m). distances: guideline distances in metres (inlet, outlet,
    lateral, top). top_clearance: top boundary height above the highest surface point (m);
    z_top: absolute top height, set by :meth:`set_z_top` once the terrain is known.
    flat_margin: width (m) of the flat ring at the edge (the blend zone inside it is as wide).
    blockage: {"initial", "final", "max", "enlarged", "frontal_area", "inlet_area"}.
    """

    boundary: np.ndarray
    edge_patch: list[str]
    H: float
    shape: str
    guideline: str
    wind_from: float
    distances: dict
    top_clearance: float
    flat_margin: float
    blockage: dict
    center: tuple[float, float] = (0.0, 0.0)
    building_extent: dict = field(default_factory=dict)
    z_top: Optional[float] = None
    z_flat: Optional[float] = None

    @property
    def wind(self) -> np.ndarray:
        """(2,) unit vector of the flow direction."""
        return wind_vectors(self.wind_from)[0]

    @property
    def footprint_area(self) -> float:
        """Plan area (m^2) of the domain."""
        return ring_area(self.boundary)

    @property
    def patch_names(self) -> list[str]:
        """The side patches in a fixed order, then top."""
        order = ["inlet", "outlet", "side_left", "side_right", "sides"]
        return [p for p in order if p in self.edge_patch] + ["top"]

    def set_z_top(self, max_surface_z: float) -> float:
        """Set and return the absolute top height: the highest surface point + top_clearance."""
        self.z_top = float(max_surface_z) + self.top_clearance
        return self.z_top

    def report(self) -> dict:
        lo, hi = self.boundary.min(axis=0), self.boundary.max(axis=0)
        return {
            "guideline": self.guideline,
            "shape": self.shape,
            "wind_from_deg": self.wind_from,
            "H": self.H,
            "distances_m": dict(self.distances),
            "top_clearance_m": self.top_clearance,
            "z_top": self.z_top,
            "flat_margin_m": self.flat_margin,
            "z_flat": self.z_flat,
            "footprint_area_m2": self.footprint_area,
            "bbox": [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])],
            "blockage": dict(self.blockage),
        }


def _building_points(buildings: list[Building]) -> list[np.ndarray]:
    pts = []
    for b in buildings:
        for poly in b.polyhedra:
            if len(poly.vertices):
                pts.append(np.asarray(poly.vertices, float))
    return pts


def _frontal_area(buildings: list[Building], n: np.ndarray) -> float:
    """Area (m^2) of the union of the buildings projected on a vertical plane with horizontal axis n.

    Heights are taken above each building's own lowest point, so the figure is the same with or
    without terrain under the buildings.
    """
    from shapely import polygons, union_all, make_valid

    tris = []
    for b in buildings:
        for poly in b.polyhedra:
            v = np.asarray(poly.vertices, float)
            if not len(v):
                continue
            t = poly.triangles()
            uv = np.stack([v[:, :2] @ n, v[:, 2] - v[:, 2].min()], axis=1)[t]  # (m,3,2)
            a = 0.5 * np.abs((uv[:, 1, 0] - uv[:, 0, 0]) * (uv[:, 2, 1] - uv[:, 0, 1])
                             - (uv[:, 2, 0] - uv[:, 0, 0]) * (uv[:, 1, 1] - uv[:, 0, 1]))
            tris.append(uv[a > 1e-9])
    if not tris:
        return 0.0
    uv = np.concatenate(tris)
    shapes = polygons(uv)
    return float(make_valid(union_all(shapes, grid_size=1e-6)).area)


def size_domain(buildings: list[Building], cfg_domain: dict, source: str = "[domain]") -> DomainSpec:
    """Size the domain from the buildings (local frame) and the [domain] configuration.

    H is the height of the tallest building (its highest minus its lowest vertex, m). Distances are
    measured from the bounding box of all buildings in the wind-aligned frame (rectangle) or from
    their bounding circle (round: radius + the largest of the inlet, outlet and lateral distances, so
    every wind direction meets its guideline). Raises CitySeamError when there is no building.
    """
    pts = _building_points(buildings)
    if not pts:
        raise CitySeamError(f"{source}: no building to size the CFD domain from")
    heights = [float(p[:, 2].max() - p[:, 2].min()) for p in pts]
    H = max(heights)
    if H <= 0:
        raise CitySeamError(f"{source}: the tallest building has no height")
    guideline = cfg_domain.get("guideline", "cost732")
    if guideline == "manual":
        mult = {k: float(cfg_domain[k]) for k in ("inlet", "outlet", "lateral", "top")}
    elif guideline in GUIDELINES:
        mult = dict(GUIDELINES[guideline])
    else:
        raise CitySeamError(f"{source} guideline = {guideline!r}: allowed are cost732, aij, manual")
    dist = {k: v * H for k, v in mult.items()}
    wind_from = float(cfg_domain.get("wind_from", 180.0))
    w, n = wind_vectors(wind_from)
    shape = cfg_domain.get("shape", "rectangle")
    xy = np.concatenate(pts)[:, :2]
    a, c = xy @ w, xy @ n
    frontal = _frontal_area(buildings, n)
    height = H + dist["top"]
    max_blockage = float(cfg_domain.get("max_blockage", 0.03))

    if shape == "rectangle":
        a0, a1 = a.min() - dist["inlet"], a.max() + dist["outlet"]
        width = (c.max() - c.min()) + 2 * dist["lateral"]
    elif shape == "round":
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        ctr = 0.5 * (lo + hi)
        r_b = float(np.max(np.linalg.norm(xy - ctr, axis=1)))
        radius = r_b + max(dist["inlet"], dist["outlet"], dist["lateral"])
        width = 2 * radius
    else:
        raise CitySeamError(f"{source} shape = {shape!r}: allowed are rectangle, round")

    initial = frontal / (width * height)
    enlarged = initial > max_blockage
    if enlarged:
        # grow width and height by the same factor s so that frontal / (s^2 W Hd) = max_blockage
        s = math.sqrt(initial / max_blockage) * (1 + 1e-9)
        extra_w = (s - 1) * width
        dist["lateral"] += extra_w / 2
        if shape == "round":
            radius += extra_w / 2
        width *= s
        dist["top"] = s * height - H
        height = H + dist["top"]
    final = frontal / (width * height)

    if shape == "rectangle":
        c0, c1 = c.min() - dist["lateral"], c.max() + dist["lateral"]
        ac = np.array([[a0, c0], [a1, c0], [a1, c1], [a0, c1]])
        boundary = ac[:, :1] * w + ac[:, 1:] * n
        edge_patch = ["side_right", "outlet", "side_left", "inlet"]
        center = tuple(float(v) for v in boundary.mean(axis=0))
        edge_dist = min(dist["inlet"], dist["outlet"], dist["lateral"])
    else:
        t = np.linspace(0, 2 * math.pi, ROUND_SIDES, endpoint=False)
        # the circumscribed polygon: its edges stay at least `radius` from the centre
        rv = radius / math.cos(math.pi / ROUND_SIDES)
        boundary = ctr + rv * np.stack([np.cos(t), np.sin(t)], axis=1)
        edge_patch = ["sides"] * ROUND_SIDES
        center = (float(ctr[0]), float(ctr[1]))
        edge_dist = radius - r_b
    flat_margin = float(cfg_domain.get("flat_margin", 0.0)) or 0.25 * edge_dist
    if 2 * flat_margin >= edge_dist:
        raise CitySeamError(f"{source} flat_margin = {flat_margin}: the flat ring and its blend zone "
                            f"(2 x {flat_margin:.1f} m) must stay clear of the buildings "
                            f"({edge_dist:.1f} m from the domain edge)")
    return DomainSpec(
        boundary=np.asarray(boundary, float), edge_patch=edge_patch, H=H, shape=shape,
        guideline=guideline, wind_from=wind_from, distances={k: float(v) for k, v in dist.items()},
        top_clearance=float(dist["top"]), flat_margin=flat_margin,
        blockage={"initial": initial, "final": final, "max": max_blockage, "enlarged": bool(enlarged),
                  "frontal_area_m2": frontal, "inlet_area_m2": width * height},
        center=center,
        building_extent={"along": [float(a.min()), float(a.max())], "across": [float(c.min()), float(c.max())]},
    )


class EasedGround:
    """A ground whose heights blend into a flat ring at the domain edge.

    Within ``flat_margin`` of the edge the height is ``z_flat`` (the mean ground height along the
    inner edge of the blend zone); over the next ``flat_margin`` it blends smoothly (C1) into the
    original ground. ``sample(xy (n,2)) -> z (n,)``.
    """

    def __init__(self, ground, spec: DomainSpec):
        from shapely import Polygon

        self.ground = ground
        self.margin = float(spec.flat_margin)
        self.ring = Polygon(spec.boundary).exterior
        inner = Polygon(spec.boundary).buffer(-2 * self.margin, join_style="mitre")
        probe = np.asarray(inner.exterior.segmentize(max(self.margin, 1.0) / 2).coords)[:-1]
        self.z_flat = float(np.mean(ground.sample(probe))) if len(probe) else float(ground.sample(spec.boundary).mean())
        spec.z_flat = self.z_flat

    def sample(self, xy: np.ndarray) -> np.ndarray:
        import shapely

        xy = np.asarray(xy, float).reshape(-1, 2)
        z = np.asarray(self.ground.sample(xy), float)
        if self.margin <= 0:
            return z
        d = shapely.distance(self.ring, shapely.points(xy))
        t = np.clip((d - self.margin) / self.margin, 0.0, 1.0)
        wgt = t * t * (3 - 2 * t)
        return self.z_flat + wgt * (z - self.z_flat)


def ease_ground(ground, spec: DomainSpec) -> EasedGround:
    """Wrap ``ground`` (anything with ``sample(xy (n,2)) -> z (n,)``) with the flat edge ring of ``spec``."""
    return EasedGround(ground, spec)


# ---------------------------------------------------------------------------------------------
# closing the domain


def _boundary_loop(faces: np.ndarray, source: str) -> np.ndarray:
    """The vertex indices (k,) of the single open boundary loop of a surface, in edge order."""
    # directed boundary edges, in the faces' own orientation
    d = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    und = np.sort(d, axis=1)
    _, inv, counts = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    bd = d[counts[inv.ravel()] == 1]
    if len(bd) == 0:
        raise CitySeamError(f"{source}: the surface has no open boundary along the domain edge")
    nxt = {}
    for a, b in bd:
        if a in nxt:
            raise CitySeamError(f"{source}: the surface boundary is not a simple loop (vertex {a} is pinched)")
        nxt[int(a)] = int(b)
    start = int(bd[0, 0])
    loop = [start]
    while True:
        v = nxt.get(loop[-1])
        if v is None:
            raise CitySeamError(f"{source}: the surface boundary is not closed at vertex {loop[-1]}")
        if v == start:
            break
        loop.append(v)
        if len(loop) > len(bd):
            raise CitySeamError(f"{source}: the surface boundary is not a simple loop")
    if len(loop) != len(bd):
        raise CitySeamError(f"{source}: the surface has more than one open boundary loop ({len(bd)} boundary "
                            f"edges, one loop has {len(loop)}); holes or gaps in the surface must be closed first")
    return np.asarray(loop, dtype=np.int64)


def _ladder(row_a: np.ndarray, sa: np.ndarray, row_b: np.ndarray, sb: np.ndarray) -> list:
    """Triangles between two rows of vertex ids with increasing abscissae (both start and end together)."""
    tris = []
    i = j = 0
    na, nb = len(row_a), len(row_b)
    while i < na - 1 or j < nb - 1:
        if j == nb - 1 or (i < na - 1 and sa[i + 1] <= sb[j + 1]):
            tris.append((row_a[i], row_a[i + 1], row_b[j]))
            i += 1
        else:
            tris.append((row_a[i], row_b[j + 1], row_b[j]))
            j += 1
    return tris


def _hex_grid(poly: np.ndarray, h: float) -> np.ndarray:
    """Points (n,2) of a triangular lattice of spacing h strictly inside a convex polygon, >= 0.6 h from its edges."""
    import shapely

    shp = shapely.Polygon(poly)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    dy = h * math.sqrt(3) / 2
    ys = np.arange(lo[1] + dy / 2, hi[1], dy)
    pts = []
    for k, y in enumerate(ys):
        xs = np.arange(lo[0] + (h / 2 if k % 2 else 0.0), hi[0], h)
        pts.append(np.stack([xs, np.full_like(xs, y)], axis=1))
    if not pts:
        return np.zeros((0, 2))
    p = np.concatenate(pts)
    inside = shapely.contains_xy(shp, p[:, 0], p[:, 1])
    p = p[inside]
    keep = shapely.distance(shp.exterior, shapely.points(p)) > 0.6 * h
    return p[keep]


def close_domain(surface: Surface, spec: DomainSpec, cfg_domain: dict, *, max_size: Optional[float] = None,
                 grading: float = 0.3, tol: Optional[Tolerances] = None, source: str = "[domain]") -> Surface:
    """Close a city surface into the boundary of the fluid domain.

    surface: the seamless surface (terrain + buildings), one open boundary loop along
    ``spec.boundary``; every polygon corner must be a loop vertex. Its faces may face either way.
    Adds the side walls (one panel per polygon edge, rows graded from the terrain edge spacing
    by ``1 + grading`` per row up to ``max_size``) and the top at ``spec.z_top`` (set from the surface
    if not yet set), meshed with spacing ``max_size`` (default: the largest edge along the terrain
    edge). Patches: terrain, buildings (or building_<bid> with cfg_domain["patch_per_building"]),
    other surface patches as they are, then the side patches and top.

    Returns a Surface whose faces point out of the fluid (positive signed volume). Raises
    CitySeamError when the surface does not meet the domain edge or the result is not closed.
    """
    tol = tol or Tolerances()
    V = np.asarray(surface.vertices, float)
    F = np.asarray(surface.faces, np.int64)
    P = np.asarray(surface.patch, np.int64)
    names = list(surface.patch_names)
    if len(F) == 0:
        raise CitySeamError(f"{source}: the surface is empty")

    # orientation: the fluid lies above the terrain, so the outward normal of the fluid points down there
    if "terrain" in names:
        sel = P == names.index("terrain")
    else:
        sel = np.ones(len(F), bool)
    a, b, c = V[F[sel, 0]], V[F[sel, 1]], V[F[sel, 2]]
    if np.cross(b - a, c - a)[:, 2].sum() > 0:
        F = F[:, ::-1].copy()

    # patch renaming: building_* -> buildings unless one patch per building is wanted
    per_building = bool(cfg_domain.get("patch_per_building", False))
    out_names: list[str] = []
    remap = np.zeros(len(names), np.int64)
    for k, nm in enumerate(names):
        target = "buildings" if (nm.startswith("building") and not per_building) else nm
        if target not in out_names:
            out_names.append(target)
        remap[k] = out_names.index(target)
    P = remap[P]

    loop = _boundary_loop(F, source)
    # the fluid-outward faces traverse the boundary loop clockwise seen from above; we want CCW
    if ring_area(V[loop, :2]) < 0:
        loop = loop[::-1]
    poly = np.asarray(spec.boundary, float)
    k = len(poly)
    scale = float(np.max(np.ptp(poly, axis=0)))
    eps = max(10 * tol.precision, 1e-9 * scale)
    # locate every loop vertex on the polygon: edge index and abscissa
    lp = V[loop, :2]
    best_d = np.full(len(loop), np.inf)
    best_e = np.zeros(len(loop), np.int64)
    best_s = np.zeros(len(loop))
    lengths = np.zeros(k)
    for e in range(k):
        p0, p1 = poly[e], poly[(e + 1) % k]
        dv = p1 - p0
        L = float(np.linalg.norm(dv))
        lengths[e] = L
        s = np.clip((lp - p0) @ dv / L, 0, L)
        d = np.linalg.norm(lp - (p0 + np.outer(s / L, dv)), axis=1)
        better = d < best_d - 1e-12
        best_d[better], best_e[better], best_s[better] = d[better], e, s[better]
    if best_d.max() > eps:
        i = int(np.argmax(best_d))
        raise CitySeamError(f"{source}: the surface edge does not follow the domain boundary: vertex "
                            f"{V[loop[i]].round(3).tolist()} is {best_d[i]:.3f} m away from it")
    corner_ids = []
    for e in range(k):
        d = np.linalg.norm(lp - poly[e], axis=1)
        i = int(np.argmin(d))
        if d[i] > eps:
            raise CitySeamError(f"{source}: the domain corner {poly[e].round(3).tolist()} is not a vertex of "
                                "the surface edge (the terrain must be meshed up to the domain corners)")
        corner_ids.append(i)
    # rotate the loop to start at corner 0; corners must then appear in order
    loop = np.roll(loop, -corner_ids[0])
    lp = V[loop, :2]
    pos = [(ci - corner_ids[0]) % len(loop) for ci in corner_ids]
    if any(pos[i] >= pos[i + 1] for i in range(k - 1)):
        raise CitySeamError(f"{source}: the surface edge does not run along the domain boundary in order")
    pos.append(len(loop))

    # rows: global levels so that the corner columns are shared by neighbouring panels
    zb = V[loop, 2]
    z_top = spec.z_top if spec.z_top is not None else spec.set_z_top(float(V[:, 2].max()))
    if z_top <= zb.max() + eps:
        raise CitySeamError(f"{source}: the domain top z = {z_top:.2f} is not above the terrain edge")
    edge_len = np.linalg.norm(np.diff(np.vstack([lp, lp[:1]]), axis=0), axis=1)
    h0 = float(np.median(edge_len))
    hmax = float(max_size) if max_size else float(edge_len.max())
    hmax = max(hmax, h0)
    depth = float(z_top - zb.min())
    steps, h = [], h0
    while sum(steps) < depth:
        steps.append(h)
        h = min(h * (1 + grading), hmax)
    t_levels = np.cumsum(steps) / sum(steps)
    t_levels[-1] = 1.0
    row_h = np.array(steps[1:] + [h])  # spacing along row r (r >= 1) ~ its height step

    new_pts: list[np.ndarray] = []
    n0 = len(V)

    def add(p: np.ndarray) -> np.ndarray:
        base = n0 + sum(len(q) for q in new_pts)
        new_pts.append(p)
        return np.arange(base, base + len(p), dtype=np.int64)

    corner_cols: dict[int, np.ndarray] = {}
    for e in range(k):  # corner columns: the corner's loop vertex, then one point per row
        vid = loop[pos[e]]
        z = zb[pos[e]] + (z_top - zb[pos[e]]) * t_levels
        corner_cols[e] = np.concatenate([[vid], add(np.column_stack([np.repeat(poly[e][None], len(z), 0), z]))])

    side_faces, side_patch, top_loop = [], [], []
    for e in range(k):
        p0, p1 = poly[e], poly[(e + 1) % k]
        L = lengths[e]
        dv = (p1 - p0) / L
        idx = np.arange(pos[e], pos[e + 1] + 1) % len(loop)
        row = loop[idx]
        s = (lp[idx] - p0) @ dv
        s[0], s[-1] = 0.0, L
        zrow = zb[idx]
        rows, ss = [row], [s]
        for r, t in enumerate(t_levels):
            m = max(1, int(math.ceil(L / row_h[r] - 0.3)))
            sr = np.linspace(0.0, L, m + 1)
            zr = np.interp(sr, s, zrow)
            zr = zr + (z_top - zr) * t
            ids = np.empty(m + 1, np.int64)
            ids[0], ids[-1] = corner_cols[e][r + 1], corner_cols[(e + 1) % k][r + 1]
            if m > 1:
                ids[1:-1] = add(np.column_stack([p0 + np.outer(sr[1:-1], dv), zr[1:-1]]))
            rows.append(ids)
            ss.append(sr)
        tris = []
        for r in range(len(rows) - 1):
            tris += _ladder(rows[r], ss[r], rows[r + 1], ss[r + 1])
        side_faces.append(np.asarray(tris, np.int64))
        side_patch.append(np.full(len(tris), -1 - e))  # resolved below
        top_loop.append(rows[-1][:-1])
    allV = np.vstack([V] + new_pts)
    # outward orientation of each side panel: normal (dv_y, -dv_x) for a CCW polygon
    for e in range(k):
        p0, p1 = poly[e], poly[(e + 1) % k]
        out = np.array([p1[1] - p0[1], -(p1[0] - p0[0]), 0.0])
        t = side_faces[e]
        nrm = np.cross(allV[t[:, 1]] - allV[t[:, 0]], allV[t[:, 2]] - allV[t[:, 0]])
        flip = nrm @ out < 0
        t[flip] = t[flip][:, ::-1]

    # the top: boundary = the top rows, interior = a triangular lattice, Delaunay (the polygon is convex)
    from scipy.spatial import Delaunay

    tl = np.concatenate(top_loop)
    inner = _hex_grid(poly, float(row_h[-1]))
    top_ids = np.concatenate([tl, add(np.column_stack([inner, np.full(len(inner), z_top)]))])
    allV = np.vstack([V] + new_pts)
    tri = Delaunay(allV[top_ids, :2], qhull_options="Qbb Qc Qz Q12").simplices
    ttri = top_ids[tri]
    ar = triangle_areas(allV, ttri)
    ttri = ttri[ar > 1e-9 * scale * scale]
    nrm = np.cross(allV[ttri[:, 1]] - allV[ttri[:, 0]], allV[ttri[:, 2]] - allV[ttri[:, 0]])
    flip = nrm[:, 2] < 0
    ttri[flip] = ttri[flip][:, ::-1]
    tb = boundary_edges(ttri)
    want = np.sort(np.column_stack([tl, np.roll(tl, -1)]), axis=1)
    if len(tb) != len(want) or not np.array_equal(np.unique(tb, axis=0), np.unique(want, axis=0)):
        raise CitySeamError(f"{source}: meshing the domain top failed (its edge does not match the side walls)")

    # patches
    for pname in spec.patch_names:
        if pname not in out_names:
            out_names.append(pname)
    sp = [np.full(len(side_faces[e]), out_names.index(spec.edge_patch[e])) for e in range(k)]
    faces = np.vstack([F] + side_faces + [ttri])
    patch = np.concatenate([P] + sp + [np.full(len(ttri), out_names.index("top"))])
    closed = Surface(vertices=allV, faces=faces.astype(np.int64), patch=patch.astype(np.int64), patch_names=out_names)
    verify_closed(closed, source)
    return closed


def verify_closed(closed: Surface, source: str = "[domain]") -> float:
    """Check that a closed boundary is watertight and outward oriented; return its volume (m^3)."""
    if not is_watertight(closed.faces):
        bad = boundary_edges(closed.faces)
        raise CitySeamError(f"{source}: the closed domain boundary is not watertight "
                            f"({len(bad)} open edges, e.g. at {closed.vertices[bad[0, 0]].round(3).tolist()})")
    if not is_consistently_oriented(closed.faces):
        raise CitySeamError(f"{source}: the closed domain boundary is not consistently oriented")
    vol = signed_volume(closed.vertices, closed.faces)
    if vol <= 0:
        raise CitySeamError(f"{source}: the closed domain boundary is oriented inwards (volume {vol:.1f} m^3)")
    return vol


def patch_areas(surface: Surface) -> dict[str, float]:
    """Area (m^2) of each patch of a surface."""
    a = triangle_areas(surface.vertices, surface.faces)
    sums = np.bincount(surface.patch, weights=a, minlength=len(surface.patch_names))
    return {nm: float(sums[i]) for i, nm in enumerate(surface.patch_names)}
