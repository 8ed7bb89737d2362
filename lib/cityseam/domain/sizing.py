"""Sizing the CFD domain by the urban-CFD guidelines, and the names and kinds of its patches.

* :func:`size_domain` sizes a rectangle aligned with the wind (or a round domain) from the tallest
  building H: COST Action 732 (Franke et al. 2007: inlet 5H, lateral 5H, top 5H above the tallest
  building, outlet 15H), AIJ (Tominaga et al. 2008: outlet at least 10H) or manual multiples of H.
  The blockage ratio (frontal area of the buildings projected on the inlet plane / inlet area) is
  computed and, above ``max_blockage``, the lateral and top distances are grown until it is met.

Frame: local metres, x east, y north, z up. ``wind_from`` is degrees clockwise from north, the
direction the wind comes from (meteorological convention): 270 = westerly wind blowing towards +x.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.geometry import ring_area
from cityseam.core.model import Building, CitySeamError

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
    from shapely import make_valid, polygons, union_all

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


def terrain_scale(site: dict, cfg_domain: dict, source: str = "[domain]") -> float:
    """The height scale H (m) of a terrain-only site (no buildings): [domain] terrain_height when set,
    else the terrain's relief site["relief"] (the DEM's highest minus its lowest value, m), the
    height a hill or ridge puts in the wind's way as the tallest building does in a city. Raises
    CitySeamError when both are 0 (flat ground gives no scale)."""
    H = float(cfg_domain.get("terrain_height", 0.0) or 0.0) or float(site.get("relief", 0.0))
    if not H > 0:
        raise CitySeamError(f"{source}: a terrain-only site whose DEM is flat has no height scale for the domain's "
                            "distances; set [domain] terrain_height (m)")
    return H


def size_domain(buildings: list[Building], cfg_domain: dict, source: str = "[domain]",
                site: Optional[dict] = None) -> DomainSpec:
    """Size the domain from the buildings (local frame) and the [domain] configuration.

    H is the height of the tallest building (its highest minus its lowest vertex, m). Distances are
    measured from the bounding box of all buildings in the wind-aligned frame (rectangle) or from
    their bounding circle (round: radius + the largest of the inlet, outlet and lateral distances, so
    every wind direction meets its guideline). A terrain-only site (no buildings) gives ``site``:
    {"extent": (xmin, ymin, xmax, ymax) of the DEM (local, m), "relief": m}; its distances are
    multiples of :func:`terrain_scale`'s H measured from that extent, and its blockage (no building
    frontal area) is 0. Raises CitySeamError when there is no building and no site.
    """
    pts = _building_points(buildings)
    if not pts and site is not None:
        H = terrain_scale(site, cfg_domain, source)
        x0, y0, x1, y1 = (float(v) for v in site["extent"])
        pts = [np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])]
    elif not pts:
        raise CitySeamError(f"{source}: no building to size the CFD domain from")
    else:
        H = max(float(p[:, 2].max() - p[:, 2].min()) for p in pts)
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
    if edge_dist <= 0:
        zero = [k for k in ("inlet", "outlet", "lateral") if dist.get(k, 1.0) <= 0] if shape == "rectangle" else []
        keys = ", ".join(f"{k} = {cfg_domain.get(k)}" for k in zero) or f"the {guideline} distances"
        raise CitySeamError(f"{source} {keys}: the domain edge must lie beyond the buildings (a distance of 0 "
                            "puts the inflow or outflow boundary on a building); use at least a few multiples of H")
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
