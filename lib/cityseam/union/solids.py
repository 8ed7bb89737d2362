"""Building prisms as plain arrays and as OpenCASCADE B-rep solids, and the way back.

A footprint (shell CCW, holes CW, local frame, metres) extruded from ``z0 + base`` to ``z0 + top``
is a closed prism. :func:`prism` gives it as a :class:`~cityseam.core.model.Polyhedron` (numpy arrays,
no FreeCAD); :func:`prism_solid` as a valid ``Part.Solid``. :func:`polyhedron_to_solid` turns any
closed planar-faced polyhedron into a ``Part.Solid`` with shared edges (what STEP needs), and
:func:`shape_to_polyhedra` reads planar OCC shapes (e.g. a fused cluster) back into polyhedra.

Face layout of a prism (the same in the arrays and in the solid):
  face 0: bottom, outward normal -z (outer loop = shell reversed, hole loops = holes reversed);
  face 1: top, outward normal +z (outer loop = shell, hole loops = holes);
  faces 2..: one quad per ring edge, shell edges first, then each hole's edges, in ring order.
So a prism of a footprint with rings of n0, n1, ... vertices has 2 + n0 + n1 + ... faces.
"""
from __future__ import annotations

import numpy as np

from cityseam.core.geometry import face_normal, polygon_area, ring_area
from cityseam.core.model import CitySeamError, Footprint, Polyhedron

__all__ = ["prism", "prism_solid", "prism_volume", "polyhedron_to_solid", "shape_to_polyhedra",
           "polyhedron_volume", "polyhedron_area", "ground_outlines", "footprint_area",
           "prism_area", "prism_ground_outlines", "polyhedron_faces",
           "polyhedron_triangles"]


def _rings(fp: Footprint) -> list[np.ndarray]:
    """The footprint's rings (shell first, then holes) as (n,2) float64 arrays."""
    rings = [np.asarray(fp.shell, dtype=np.float64)[:, :2]]
    rings += [np.asarray(h, dtype=np.float64)[:, :2] for h in fp.holes]
    for r in rings:
        if len(r) < 3:
            raise CitySeamError(f"footprint {fp.key}: a ring has {len(r)} vertices (at least 3 needed)")
    if not fp.top > fp.base:
        raise CitySeamError(f"footprint {fp.key}: top {fp.top} m is not above base {fp.base} m")
    return rings


def prism(fp: Footprint, z0: float = 0.0) -> Polyhedron:
    """The closed prism of ``fp`` from ``z0 + fp.base`` to ``z0 + fp.top`` (metres).

    Returns a Polyhedron with vertices (2N,3) float64 -- the N ring vertices (shell, then holes,
    in ring order) at the bottom, then the same N at the top -- and 2 + N faces laid out as in
    the module docstring, every outer loop counter-clockwise seen from outside.
    """
    rings = _rings(fp)
    xy = np.concatenate(rings)
    n = len(xy)
    zb, zt = z0 + float(fp.base), z0 + float(fp.top)
    vertices = np.empty((2 * n, 3), dtype=np.float64)
    vertices[:n, :2] = xy
    vertices[:n, 2] = zb
    vertices[n:, :2] = xy
    vertices[n:, 2] = zt
    starts = np.cumsum([0] + [len(r) for r in rings])
    loops = [np.arange(starts[i], starts[i + 1], dtype=np.int64) for i in range(len(rings))]
    bottom = [loop[::-1].copy() for loop in loops]
    top = [loop + n for loop in loops]
    faces: list[list[np.ndarray]] = [bottom, top]
    for loop in loops:
        nxt = np.roll(loop, -1)
        # quad (b_i, b_j, t_j, t_i) faces the right-hand side of the edge i -> j: outside for the
        # CCW shell, and into the courtyard (away from the solid) for a CW hole
        quads = np.stack([loop, nxt, nxt + n, loop + n], axis=1)
        faces.extend([q] for q in quads)
    return Polyhedron(vertices=vertices, faces=faces)


def prism_volume(fp: Footprint) -> float:
    """Volume (m^3) of the prism of ``fp``: polygon area (holes subtracted) x (top - base)."""
    return polygon_area(np.asarray(fp.shell, float), [np.asarray(h, float) for h in fp.holes]) * (
        float(fp.top) - float(fp.base))


def prism_area(fp: Footprint) -> float:
    """Boundary surface area (m^2) of the prism of ``fp``: 2 x polygon area + all ring perimeters x height."""
    rings = [np.asarray(fp.shell, float)[:, :2]] + [np.asarray(h, float)[:, :2] for h in fp.holes]
    perimeter = sum(float(np.linalg.norm(np.roll(r, -1, axis=0) - r, axis=1).sum()) for r in rings)
    return 2.0 * polygon_area(rings[0], rings[1:]) + perimeter * (float(fp.top) - float(fp.base))


def prism_ground_outlines(fp: Footprint, z_ground: float, eps: float) -> list[np.ndarray]:
    """Ground outlines of one prism (as :func:`ground_outlines` would find them): the shell (CCW) and
    holes (CW) as (n,3) loops at ``z_ground`` when the prism starts within ``eps`` of it, else []."""
    if abs(float(fp.base)) > eps:
        return []
    out = []
    for r in [fp.shell] + list(fp.holes):
        r = np.asarray(r, float)[:, :2]
        out.append(np.column_stack([r, np.full(len(r), float(z_ground))]))
    return out


def _vec(p):
    from cityseam.core.occ import app

    return app().Vector(float(p[0]), float(p[1]), float(p[2]))


def _polygon_wire(Part, ring2d: np.ndarray, z: float):
    pts = [_vec((x, y, z)) for x, y in ring2d]
    return Part.makePolygon(pts + [pts[0]])


def prism_solid(fp: Footprint, z0: float = 0.0, check: bool = False):
    """The prism of ``fp`` as a ``Part.Solid`` with positive volume (same faces as :func:`prism`).

    Built as the planar face (shell with hole wires) at ``z0 + base``, oriented up, extruded by
    ``top - base``. Such an extrusion is valid whenever its face is, and the face is valid when the
    footprint is (a GEOS-valid polygon on the snap grid, as the ingest guarantees), so by default
    only a cheap check runs: the face area must equal the polygon's (holes subtracted). OCC's full
    checks cost more than building the prism; ``check=True`` runs them (the face's and the solid's
    ``isValid()`` and the solid's volume).
    Raises CitySeamError when OpenCASCADE does not accept the footprint.
    """
    from cityseam.core.occ import part

    Part = part()
    rings = _rings(fp)
    zb = z0 + float(fp.base)
    try:
        wires = [_polygon_wire(Part, r, zb) for r in rings]
        face = Part.Face(wires) if len(wires) > 1 else Part.Face(wires[0])
        area = polygon_area(rings[0], rings[1:])
        if check and not face.isValid():
            raise CitySeamError(f"footprint {fp.key}: OpenCASCADE finds its polygon invalid "
                                f"(rings crossing or holes outside the shell)")
        if abs(face.Area - area) > 1e-7 * max(area, 1.0):  # OCC integrates areas to ~1e-8 relative
            raise CitySeamError(f"footprint {fp.key}: OpenCASCADE face area {face.Area} m^2 differs from the "
                                f"polygon area {area} m^2 (rings crossing or holes outside the shell)")
        u0, _, v0, _ = face.ParameterRange
        if face.normalAt(u0, v0).z < 0:
            face.reverse()
        solid = face.extrude(_vec((0.0, 0.0, float(fp.top) - float(fp.base))))
    except CitySeamError:
        raise
    except Exception as exc:  # OCC raises Part.OCCError / RuntimeError
        raise CitySeamError(f"footprint {fp.key}: OpenCASCADE cannot build its prism: {exc}") from exc
    if solid.ShapeType != "Solid":
        solids = solid.Solids
        if len(solids) != 1:
            raise CitySeamError(f"footprint {fp.key}: extrusion gave {len(solids)} solids")
        solid = solids[0]
    if check:
        volume = solid.Volume
        if not solid.isValid() or abs(volume - prism_volume(fp)) > 1e-9 * max(volume, 1.0):
            raise CitySeamError(f"footprint {fp.key}: its prism is not a valid solid (volume {volume} m^3)")
    return solid


#: distance (m) below which OpenCASCADE takes two points for one (Precision::Confusion)
OCC_CONFUSION = 1e-7


def _find(parent: np.ndarray, i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = int(parent[i])
    return i


def coincident_face_vertices(poly: Polyhedron, eps: float = OCC_CONFUSION) -> np.ndarray:
    """(n,) int64: per vertex the index it is one with, for vertices that coincide within one face.

    A face may meet itself at a point: a hole touching its outer loop (or another hole) at a
    vertex, e.g. the roof of a low part around a tower whose footprint touches the part's outline
    at one corner. The walk keeps one vertex per loop there (two indices, same point), which is a
    proper closed 2-manifold boundary. OpenCASCADE needs one vertex: two wires of a face passing
    through the same point by different vertices intersect (BRepCheck), and then ShapeFix rebuilds
    the face with new edges that no neighbour shares, so the shell is no longer closed. Vertices of
    one face closer than ``eps`` (m) are therefore mapped to the smallest index among them (union
    over all faces, so the neighbouring faces use the merged vertex too); every other vertex maps
    to itself.
    """
    V = np.asarray(poly.vertices, dtype=np.float64)
    parent = np.arange(len(V), dtype=np.int64)
    merged = False
    for face in poly.faces:
        idx = np.unique(np.concatenate([np.asarray(loop, dtype=np.int64) for loop in face]))
        if len(idx) < 4:
            continue
        P = V[idx]
        order = np.argsort(P[:, 0], kind="stable")
        xs = P[order, 0]
        hi = np.searchsorted(xs, xs + eps, side="right")
        for a in np.nonzero(hi - np.arange(len(xs)) > 1)[0]:
            for b in range(a + 1, int(hi[a])):
                i, j = int(idx[order[a]]), int(idx[order[b]])
                if np.linalg.norm(V[i] - V[j]) <= eps:
                    ri, rj = _find(parent, i), _find(parent, j)
                    if ri != rj:
                        parent[max(ri, rj)] = min(ri, rj)
                        merged = True
    if merged:
        for i in range(len(V)):
            parent[i] = _find(parent, i)
    return parent


def _split_at_repeats(loop: np.ndarray) -> list[np.ndarray]:
    """A closed loop of vertex indices cut into simple loops where it passes a vertex again.

    E.g. [0, 1, 2, 3, 1, 4] (vertex 1 twice) -> [1, 2, 3] and [0, 1, 4]. Pieces with fewer than 3
    vertices (an edge walked there and back, a zero-length edge) bound no area and are dropped.
    """
    path: list[int] = []
    at: dict[int, int] = {}
    pieces = []
    for v in loop.tolist() + [int(loop[0])]:
        k = at.get(v)
        if k is None:
            at[v] = len(path)
            path.append(v)
            continue
        piece = path[k:]
        for w in piece[1:]:
            del at[w]
        del path[k + 1:]
        if len(piece) >= 3:
            pieces.append(np.asarray(piece, dtype=np.int64))
    return pieces


def _loop_area(V: np.ndarray, loop: np.ndarray, n: np.ndarray) -> float:
    """Signed area (m^2) of a planar loop, positive when counter-clockwise seen along -n (from the n side)."""
    p = V[loop] - V[loop[0]]
    return 0.5 * float(np.dot(np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0), n))


def _inside(V: np.ndarray, outer: np.ndarray, hole: np.ndarray, n: np.ndarray) -> bool:
    """Whether ``hole`` lies in the loop ``outer`` (same plane, normal n): even-odd test of the first
    hole vertex (or hole edge midpoint) that is not on ``outer``, in the plane's dominant projection."""
    drop = int(np.argmax(np.abs(n)))
    keep = [i for i in range(3) if i != drop]
    ring = V[outer][:, keep]
    shared = set(outer.tolist())
    pts = [V[i][keep] for i in hole.tolist() if i not in shared]
    if not pts:
        pts = [0.5 * (V[a][keep] + V[b][keep]) for a, b in zip(hole.tolist(), np.roll(hole, -1).tolist())]
    x, y = pts[0]
    x0, y0 = ring[:, 0], ring[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    cross = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return bool(np.count_nonzero(cross & (xs > x)) % 2)


def simple_face_loops(V: np.ndarray, loops: list[np.ndarray], n: np.ndarray) -> list[list[np.ndarray]]:
    """One planar face's loops (index arrays into V (n,3), outer first) as faces OCC accepts.

    OpenCASCADE wants each wire simple (no vertex twice) and a hole wire may share vertices with the
    outer wire but not cross it. A loop passing a vertex twice (the outer loop and a hole touching
    at a point written as one loop, or two lobes meeting at a point) is cut there into simple loops;
    each piece counter-clockwise about the unit normal ``n`` (the face's outward normal) is an outer
    loop, each clockwise one a hole, given to the smallest outer loop holding it. Returns one list of
    loops (outer first, then its holes) per resulting face: ``[loops]`` itself when every loop is
    simple (the usual case).
    """
    if all(len(np.unique(lp)) == len(lp) for lp in loops):
        return [loops]
    pieces = [q for lp in loops for q in _split_at_repeats(lp)]
    areas = [_loop_area(V, q, n) for q in pieces]
    outers = [k for k, a in enumerate(areas) if a > 0]
    holes = [k for k, a in enumerate(areas) if a < 0]
    if not outers:
        raise CitySeamError(f"a face's loops have no counter-clockwise piece (areas {areas} m^2)")
    groups = {k: [pieces[k]] for k in outers}
    for h in holes:
        around = [k for k in outers if _inside(V, pieces[k], pieces[h], n)] if len(outers) > 1 else outers
        if not around:
            raise CitySeamError(f"a hole loop of a face (area {-areas[h]:.6g} m^2) lies in none of its outer loops")
        groups[min(around, key=lambda k: areas[k])].append(pieces[h])
    return [groups[k] for k in outers]


def _occ_faces(poly: Polyhedron):
    """Part.Face per polyhedron face, sharing one OCC vertex/edge per polyhedron vertex/edge,
    each oriented by its outer loop (counter-clockwise seen from outside). Vertices of one face
    at the same point are one OCC vertex (:func:`coincident_face_vertices`)."""
    from cityseam.core.occ import part

    Part = part()
    V = np.asarray(poly.vertices, dtype=np.float64)
    canon = coincident_face_vertices(poly)
    occ_vertices: dict[int, object] = {}
    occ_edges: dict[tuple[int, int], object] = {}

    def vertex(i: int):
        v = occ_vertices.get(i)
        if v is None:
            v = occ_vertices[i] = Part.Vertex(_vec(V[i]))
        return v

    def edge(a: int, b: int):
        key = (a, b) if a < b else (b, a)
        e = occ_edges.get(key)
        if e is None:
            e = occ_edges[key] = Part.Edge(vertex(key[0]), vertex(key[1]))
        return e

    faces = []
    for face in poly.faces:
        n = face_normal(V[np.asarray(face[0], dtype=np.int64)])
        for group in simple_face_loops(V, [canon[np.asarray(loop, dtype=np.int64)] for loop in face], n):
            wires = []
            for loop in group:
                loop = loop.tolist()
                wires.append(Part.Wire([edge(loop[k], loop[(k + 1) % len(loop)]) for k in range(len(loop))]))
            f = Part.Face(wires) if len(wires) > 1 else Part.Face(wires[0])
            if len(wires) > 1 and not f.isValid():
                # Part.Face(wires) may take a hole wire of shared edges the wrong way round (the face
                # area becomes outer + hole): turn the holes around, else let ShapeFix_Face do it
                g = Part.Face([wires[0]] + [w.reversed() for w in wires[1:]])
                if g.isValid():
                    f = g
                else:
                    f.fix(1e-7, 1e-7, 1e-7)
            u0, _, v0, _ = f.ParameterRange
            fn = f.normalAt(u0, v0)
            if fn.x * n[0] + fn.y * n[1] + fn.z * n[2] < 0:
                f.reverse()
            faces.append(f)
    return faces


def polyhedron_faces(poly: Polyhedron) -> list:
    """The polyhedron's faces as Part.Face objects with shared edges (no solid is made)."""
    try:
        return _occ_faces(poly)
    except Exception as exc:
        raise CitySeamError(f"polyhedron with {len(poly.faces)} faces: OpenCASCADE cannot build its faces: "
                            f"{exc}") from exc


def polyhedron_to_solid(poly: Polyhedron):
    """A ``Part.Solid`` from a closed polyhedron with planar polygon faces (loops as in Polyhedron).

    Every vertex and every undirected edge becomes one OCC vertex / edge shared by the faces
    using it, so the shell is closed without sewing. Faces are oriented by their outer loop
    (counter-clockwise seen from outside). Raises CitySeamError when the result is not a valid
    solid with positive volume.
    """
    from cityseam.core.occ import part

    Part = part()
    faces = polyhedron_faces(poly)
    try:
        solid = Part.Solid(Part.Shell(faces))
    except Exception as exc:
        raise CitySeamError(f"polyhedron with {len(poly.faces)} faces: OpenCASCADE cannot build a solid: "
                            f"{exc}") from exc
    if solid.Volume < 0:
        solid.reverse()
    if not solid.isValid() or solid.Volume <= 0:
        raise CitySeamError(f"polyhedron with {len(poly.faces)} faces is not a valid closed solid "
                            f"(volume {solid.Volume:.6g} m^3)")
    return solid


def _index_vertices(vertices):
    """Buckets of (OCC vertex, index) by hashCode, for topological identity look-ups."""
    buckets: dict[int, list] = {}
    for i, v in enumerate(vertices):
        buckets.setdefault(v.hashCode(), []).append((v, i))
    return buckets


def _lookup(buckets, v) -> int:
    for w, i in buckets.get(v.hashCode(), ()):
        if w.isSame(v):
            return i
    raise CitySeamError("OpenCASCADE shape: a face vertex is not a vertex of its shell")


def shape_to_polyhedra(shape) -> list[Polyhedron]:
    """Planar OCC faces -> one Polyhedron per shell of ``shape`` (a Solid, Compound, Shell ...).

    Vertices are the shell's topological vertices, (n,3) float64 in the shape's coordinates;
    each face becomes a list of loops from its wires, the outer loop first and counter-clockwise
    seen from the side the OCC face normal points to (outside, for a solid's outer shell), the
    holes clockwise. Shells are taken in the order OCC lists them (solids first, their shells in
    order; an inner void shell keeps OCC's orientation, i.e. its faces point into the void).
    Raises CitySeamError for a non-planar face.
    """
    shells = []
    for solid in shape.Solids:
        shells.extend(solid.Shells)
    if not shells:
        shells = list(shape.Shells)
    out = []
    for shell in shells:
        occ_vertices = shell.Vertexes
        buckets = _index_vertices(occ_vertices)
        V = np.array([[v.X, v.Y, v.Z] for v in occ_vertices], dtype=np.float64).reshape(-1, 3)
        faces = []
        for f in shell.Faces:
            if "Plane" not in type(f.Surface).__name__:
                raise CitySeamError(f"OpenCASCADE shape: face of type {type(f.Surface).__name__} is not planar")
            u0, _, v0, _ = f.ParameterRange
            fn = f.normalAt(u0, v0)
            fn = np.array([fn.x, fn.y, fn.z])
            outer = f.OuterWire
            wires = [outer] + [w for w in f.Wires if not w.isSame(outer)]
            loops = []
            for k, w in enumerate(wires):
                idx = np.array([_lookup(buckets, v) for v in w.OrderedVertexes], dtype=np.int64)
                if len(idx) < 3:
                    continue
                ccw = float(np.dot(face_normal(V[idx]), fn)) > 0
                if ccw != (k == 0):
                    idx = idx[::-1].copy()
                loops.append(idx)
            if loops:
                faces.append(loops)
        out.append(Polyhedron(vertices=V, faces=faces))
    return out


def polyhedron_volume(poly: Polyhedron) -> float:
    """Signed volume (m^3) of a closed polyhedron (positive when its faces point outward)."""
    V = np.asarray(poly.vertices, float)
    total = 0.0
    for face in poly.faces:
        for loop in face:
            p = V[np.asarray(loop, dtype=np.int64)]
            # divergence theorem on the (planar, possibly non-convex) loop: sum over the fan triangles
            # from p[0], which is exact for any planar polygon (signed areas cancel where needed)
            a = p[0]
            b, c = p[1:-1], p[2:]
            total += float(np.einsum("j,ij->", a, np.cross(b, c)))
    return total / 6.0


def polyhedron_area(poly: Polyhedron) -> float:
    """Surface area (m^2) of a polyhedron: per face |outer loop| minus its holes (planar faces)."""
    V = np.asarray(poly.vertices, float)
    total = 0.0
    for face in poly.faces:
        n = face_normal(V[np.asarray(face[0], dtype=np.int64)])
        for k, loop in enumerate(face):
            p = V[np.asarray(loop, dtype=np.int64)]
            a = 0.5 * float(np.dot(np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0), n))
            total += abs(a) if k == 0 else -abs(a)
    return total


def footprint_area(fp: Footprint) -> float:
    """Ground area (m^2) of a footprint, holes subtracted."""
    return abs(ring_area(np.asarray(fp.shell, float))) - sum(abs(ring_area(np.asarray(h, float))) for h in fp.holes)


def ground_outlines(polyhedra: list[Polyhedron], z_ground: float, eps: float) -> list[np.ndarray]:
    """The loops of the downward faces lying on the ground, seen from above.

    A face is on the ground when all its vertices are within ``eps`` (m) of ``z_ground`` and its
    outward normal points down. Returns (n,3) float64 loops with z set exactly to ``z_ground``:
    outer loops counter-clockwise and holes clockwise seen from above (the polyhedron's face
    loops, which are seen from below, reversed). Parts floating above the ground give none.
    Order: the polyhedra's order, then face order, outer loop before its holes.
    """
    out = []
    for poly in polyhedra:
        V = np.asarray(poly.vertices, float)
        for face in poly.faces:
            outer = np.asarray(face[0], dtype=np.int64)
            if np.any(np.abs(V[outer, 2] - z_ground) > eps):
                continue
            if face_normal(V[outer])[2] >= 0:
                continue
            for loop in face:
                p = V[np.asarray(loop, dtype=np.int64)[::-1]].copy()
                p[:, 2] = z_ground
                out.append(p)
    return out


def _degenerate(V: np.ndarray, t: np.ndarray, eps: float) -> np.ndarray:
    """Mask (m,) of triangles whose height over their longest edge is below ``eps`` (m)."""
    a, b, c = V[t[:, 0]], V[t[:, 1]], V[t[:, 2]]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    longest = np.max(np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                               np.linalg.norm(a - c, axis=1)]), axis=0)
    return area2 <= eps * np.maximum(longest, 1e-300)


def _flip_degenerate(V: np.ndarray, t: np.ndarray, eps: float) -> np.ndarray:
    """Remove zero-area triangles of ONE planar face's triangulation by splitting their neighbours.

    A degenerate triangle {p, q, m} with m on its longest edge p-q is dropped and the proper
    triangle (a, b, x) across p-q (a, b = p, q in that triangle's own order) is split at m into
    (a, m, x) and (m, b, x): the same area, every vertex kept, the proper triangle's orientation
    kept (a zero-area triangle has none), no T-junction. Degenerate triangles whose neighbour is
    proper go first; repeated until none is left (step bound).
    """
    t = [list(map(int, x)) for x in t]
    for _ in range(4 * len(t) + 4):
        arr = np.asarray(t, dtype=np.int64)
        deg = _degenerate(V, arr, eps)
        if not deg.any():
            break
        edge_tris: dict[tuple[int, int], list[int]] = {}
        for j, tri in enumerate(t):
            for r in range(3):
                u, w = tri[r], tri[(r + 1) % 3]
                edge_tris.setdefault((min(u, w), max(u, w)), []).append(j)
        done = False
        for k in np.nonzero(deg)[0]:
            tri = t[int(k)]
            lengths = [np.linalg.norm(V[tri[(i + 1) % 3]] - V[tri[i]]) for i in range(3)]
            i = int(np.argmax(lengths))
            p, q, m = tri[i], tri[(i + 1) % 3], tri[(i + 2) % 3]
            for j in edge_tris.get((min(p, q), max(p, q)), ()):
                if j == k or deg[j]:
                    continue
                other = t[j]
                r = next(r for r in range(3) if {other[r], other[(r + 1) % 3]} == {p, q})
                a_, b_, x = other[r], other[(r + 1) % 3], other[(r + 2) % 3]
                t[j] = [a_, m, x]
                t.append([m, b_, x])
                del t[int(k)]
                done = True
                break
            if done:
                break
        if not done:
            raise CitySeamError("triangulation: degenerate triangles without a proper neighbour")
    else:
        raise CitySeamError("triangulation: degenerate triangles left after the step bound")
    return np.asarray(t, dtype=np.int64).reshape(-1, 3)


def polyhedron_triangles(poly: Polyhedron, eps: float = 1e-9) -> np.ndarray:
    """(m,3) int64 outward triangles of a polyhedron, in face order, without zero-area triangles.

    Convex quads and triangles (most city faces: walls) are split directly (vectorised); every
    other face goes through geometry.triangulate_faces (ear clipping). Ear clipping may put a
    zero-area triangle across collinear vertices of a face (where a neighbour's vertex splits a
    straight edge); then the long chord is used by both neighbouring faces and the mesh is not
    2-manifold. Such triangles (height below ``eps`` m) are removed by splitting their neighbour
    (see :func:`_flip_degenerate`).
    """
    from cityseam.core.geometry import triangulate_faces

    V = np.asarray(poly.vertices, dtype=np.float64)
    nf = len(poly.faces)
    quad_ids, quads, tri_ids, tris, other = [], [], [], [], []
    for fi, face in enumerate(poly.faces):
        if len(face) == 1 and len(face[0]) == 4:
            quad_ids.append(fi)
            quads.append(face[0])
        elif len(face) == 1 and len(face[0]) == 3:
            tri_ids.append(fi)
            tris.append(face[0])
        else:
            other.append(fi)
    pieces: list[tuple[np.ndarray, np.ndarray]] = []  # (face id per triangle, triangles)
    if quads:
        q = np.asarray(quads, dtype=np.int64)
        P = V[q]  # (k,4,3)
        e = np.roll(P, -1, axis=1) - P
        c = np.cross(e, np.roll(e, -1, axis=1))  # turn at each corner (k,4,3)
        n = c.sum(axis=1)
        turn = np.einsum("kij,kj->ki", c, n)
        scale = np.einsum("kij,kij->ki", e, e).max(axis=1)
        convex = np.all(turn > eps * scale[:, None] * np.linalg.norm(n, axis=1)[:, None], axis=1)
        ids = np.asarray(quad_ids, dtype=np.int64)
        qc = q[convex]
        if len(qc):
            t = np.concatenate([qc[:, [0, 1, 2]], qc[:, [0, 2, 3]]])
            pieces.append((np.concatenate([ids[convex], ids[convex]]), t))
        other.extend(ids[~convex].tolist())
    if tris:
        t = np.asarray(tris, dtype=np.int64)
        good = ~_degenerate(V, t, eps)
        pieces.append((np.asarray(tri_ids, dtype=np.int64)[good], t[good]))
        # a zero-area triangular face (three collinear vertices) bounds nothing: dropped
    for fi in sorted(other):
        ft = triangulate_faces(V, [poly.faces[fi]])
        if len(ft) and np.any(_degenerate(V, ft, eps)):
            ft = _flip_degenerate(V, ft, eps)
        pieces.append((np.full(len(ft), fi, dtype=np.int64), ft))
    if not pieces or nf == 0:
        return np.zeros((0, 3), dtype=np.int64)
    fid = np.concatenate([p[0] for p in pieces])
    t = np.concatenate([p[1] for p in pieces]).astype(np.int64).reshape(-1, 3)
    order = np.argsort(fid, kind="stable")
    return t[order]
