"""Pure array geometry shared by every stage: polygon measures, face triangulation, mesh checks.

Shapes: points (n,2) or (n,3) float64; triangles (m,3) int64. Units: metres.
"""
from __future__ import annotations

import math

import numpy as np

# the 4 faces of a positively oriented tetrahedron (a, b, c, d), each as the local indices of its
# corners, ordered so that its normal points out; face i is the one opposite corner i
TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


def ring_area(ring: np.ndarray) -> float:
    """Signed area (m^2) of an open 2D ring (n,2): positive when counter-clockwise."""
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def ring_table(rings: list[np.ndarray]):
    """The rings' vertices concatenated (P (n,...)), each one's ring (n,), the position of its ring's
    first vertex (n,), and the positions of its next and previous vertex along its ring (n,) each.
    Rings are open (first vertex not repeated): points (k,2) or index arrays (k,)."""
    n = np.array([len(r) for r in rings], dtype=np.int64)
    P = np.concatenate(rings)
    ring = np.repeat(np.arange(len(rings)), n)
    first = np.repeat(np.cumsum(n) - n, n)
    pos = np.arange(len(P)) - first
    return P, ring, first, first + (pos + 1) % np.repeat(n, n), first + (pos - 1) % np.repeat(n, n)


def vertex_angles_deg(r: np.ndarray) -> np.ndarray:
    """Angle (degrees, 0..180) at each vertex of an open ring (n,2) between its two edges (the
    interior angle, or 360 minus it at a reflex vertex)."""
    u = np.roll(r, 1, axis=0) - r
    w = np.roll(r, -1, axis=0) - r
    nu = np.linalg.norm(u, axis=1)
    nw = np.linalg.norm(w, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.einsum("ij,ij->i", u, w) / (nu * nw)
    return np.degrees(np.arccos(np.clip(np.nan_to_num(c, nan=1.0), -1.0, 1.0)))


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (radians, 0..pi) between two 2D vectors; pi/2 when one is null."""
    c = float(a @ b) / max(float(np.hypot(*a) * np.hypot(*b)), 1e-300)
    return math.acos(max(-1.0, min(1.0, c)))


def polygon_area(shell: np.ndarray, holes=()) -> float:
    """Area (m^2) of a polygon with holes, orientation ignored."""
    return abs(ring_area(shell)) - sum(abs(ring_area(h)) for h in holes)


def face_normal(points: np.ndarray) -> np.ndarray:
    """Newell normal (unit) of a planar 3D loop (n,3); its direction follows the loop's orientation."""
    p = np.asarray(points, float)
    q = np.roll(p, -1, axis=0)
    # Newell's sums, sum_i (y_i - y_i+1)(z_i + z_i+1) ..., are the sums of the cross products p_i x p_i+1
    # taken about the centroid (the same normal, better conditioned far from the origin)
    c = p.mean(axis=0)
    p, q = p - c, q - c
    n = np.array([np.dot(p[:, 1], q[:, 2]) - np.dot(p[:, 2], q[:, 1]),
                  np.dot(p[:, 2], q[:, 0]) - np.dot(p[:, 0], q[:, 2]),
                  np.dot(p[:, 0], q[:, 1]) - np.dot(p[:, 1], q[:, 0])])
    length = math.sqrt(float(n @ n))
    return n / length if length > 0 else n


def face_normals(vertices: np.ndarray, loops) -> np.ndarray:
    """:func:`face_normal` of many loops (index arrays into vertices (n,3)) at once: (f,3), the
    same bits (loops of equal length are done together, their dot products by :func:`row_dots`).
    loops: a list of index arrays, or (their indices concatenated, their lengths)."""
    if isinstance(loops, tuple):
        flat, size = np.asarray(loops[0], dtype=np.int64), np.asarray(loops[1], dtype=np.int64)
    else:
        size = np.array([len(loop) for loop in loops], dtype=np.int64)
        flat = np.concatenate([np.asarray(loop, dtype=np.int64).reshape(-1) for loop in loops]
                              + [np.zeros(0, dtype=np.int64)])
    start = np.cumsum(size) - size
    out = np.zeros((len(size), 3))
    for k in np.unique(size).tolist():
        sel = np.flatnonzero(size == k)
        p = np.asarray(vertices, float)[flat[start[sel][:, None] + np.arange(k)]]
        q = p[:, np.roll(np.arange(k), -1)]
        c = p.mean(axis=1)[:, None]
        p, q = p - c, q - c
        n = np.stack([row_dots(p[..., 1], q[..., 2]) - row_dots(p[..., 2], q[..., 1]),
                      row_dots(p[..., 2], q[..., 0]) - row_dots(p[..., 0], q[..., 2]),
                      row_dots(p[..., 0], q[..., 1]) - row_dots(p[..., 1], q[..., 0])], axis=1)
        length = np.sqrt(row_dots(n, n))[:, None]
        out[sel] = n / np.where(length > 0, length, 1.0)
    return out


def stacked_matvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """M[i] @ v[i] for stacks of matrices (g,n,m) and vectors (g,m) -> (g,n).

    np.matmul makes the same BLAS call for each item as ``M[i] @ v[i]`` does, so the results have
    the same bits (numpy's own sums of products, as in einsum or a*b + c*d, round differently from
    BLAS' fused multiply-adds): batched code reproduces per-item code exactly."""
    return (M @ v[:, :, None])[..., 0]


def row_dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a[i] . b[i] for (g,k) arrays -> (g,), the same bits as np.dot(a[i], b[i]) (see stacked_matvec)."""
    return stacked_matvec(a[:, None, :], b)[:, 0]


def _plane_basis(normal: np.ndarray):
    """Two unit vectors (u, v) with u x v = normal (unit)."""
    nx, ny, nz = (float(x) for x in normal)
    if abs(nx) < 0.9:  # u = (1, 0, 0) x n
        ux, uy, uz = 0.0, -nz, ny
    else:  # u = (0, 1, 0) x n
        ux, uy, uz = nz, 0.0, -nx
    L = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / L, uy / L, uz / L
    u = np.array([ux, uy, uz])
    v = np.array([ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux])
    return u, v


def plane_bases(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_plane_basis` of every row of normals (f,3): (u (f,3), v (f,3)), the same bits
    (rows of zero normals get NaN)."""
    nx, ny, nz = (np.asarray(normals, float)[:, k] for k in range(3))
    a = np.abs(nx) < 0.9
    ux, uy, uz = np.where(a, 0.0, nz), np.where(a, -nz, 0.0), np.where(a, ny, -nx)
    with np.errstate(invalid="ignore", divide="ignore"):
        L = np.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / L, uy / L, uz / L
    return (np.stack([ux, uy, uz], axis=1),
            np.stack([ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux], axis=1))


def triangulate_faces(vertices: np.ndarray, faces) -> np.ndarray:
    """Triangulate planar polygonal faces with holes (ear clipping, mapbox_earcut).

    vertices (n,3); faces: list of faces, each a list of loops (index arrays), outer loop first
    counter-clockwise seen from outside, holes clockwise. Returns (m,3) int64 triangles with the
    orientation of the outer loop (outward when the faces are).
    """
    import mapbox_earcut as earcut

    out = []
    for face in faces:
        outer = np.asarray(face[0], dtype=np.int64)
        if len(face) == 1 and len(outer) == 3:
            out.append(outer[None, :])
            continue
        normal = face_normal(vertices[outer])
        u, v = _plane_basis(normal)
        loops = [np.asarray(loop, dtype=np.int64) for loop in face]
        idx = np.concatenate(loops)
        pts = vertices[idx]
        uv = np.stack([pts @ u, pts @ v], axis=1)
        ends = np.cumsum([len(loop) for loop in loops]).astype(np.uint32)
        tri = np.asarray(earcut.triangulate_float64(uv, ends), dtype=np.int64).reshape(-1, 3)
        if len(tri) == 0:
            continue
        tri = idx[tri]
        # earcut's orientation is not guaranteed: make each triangle agree with the face normal
        a, b, c = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
        flip = np.einsum("ij,j->i", np.cross(b - a, c - a), normal) < 0
        tri[flip] = tri[flip][:, [0, 2, 1]]
        out.append(tri)
    if not out:
        return np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(out).astype(np.int64)


def edge_use(faces: np.ndarray):
    """Undirected edges (k,2) sorted, and how many triangles use each (k,)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e.sort(axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return edges, counts


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Edges (k,2) used by exactly one triangle."""
    edges, counts = edge_use(faces)
    return edges[counts == 1]


def is_watertight(faces: np.ndarray) -> bool:
    """True when every edge is shared by exactly two triangles."""
    if len(faces) == 0:
        return False
    _, counts = edge_use(faces)
    return bool(np.all(counts == 2))


def is_consistently_oriented(faces: np.ndarray) -> bool:
    """True when every directed edge occurs at most once (neighbours traverse shared edges oppositely)."""
    d = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, counts = np.unique(d, axis=0, return_counts=True)
    return bool(np.all(counts == 1))


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume (m^3) enclosed by a closed triangle mesh: positive when outward oriented."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def triangle_corners(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The triangles' corners per axis: [(x0, x1, x2), (y0, y1, y2), (z0, z1, z2)], each (m,).

    numpy gathers and computes on one array per axis several times faster than on (m,3) rows."""
    out = []
    for k in range(3):
        c = vertices[:, k][faces]
        out.append((c[:, 0], c[:, 1], c[:, 2]))
    return out


def norm3(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Lengths of the vectors (x, y, z), summed in the order of np.linalg.norm(axis=1) (same bits)."""
    return np.sqrt(x * x + y * y + z * z)


def triangle_cross(vertices: np.ndarray, faces: np.ndarray, corners=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p1 - p0) x (p2 - p0) per triangle as its x, y, z components (m,) each: the normal
    scaled by twice the area (the same bits as np.cross of the (m,3) rows). corners:
    triangle_corners(vertices, faces) when the caller has them."""
    (x0, x1, x2), (y0, y1, y2), (z0, z1, z2) = triangle_corners(vertices, faces) if corners is None else corners
    ux, uy, uz = x1 - x0, y1 - y0, z1 - z0
    vx, vy, vz = x2 - x0, y2 - y0, z2 - z0
    return uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Areas (m,) of the triangles (m^2)."""
    return 0.5 * norm3(*triangle_cross(vertices, faces))


def triangle_measures(vertices: np.ndarray, faces: np.ndarray,
                      engine: str = "auto") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(areas, Qt, |n_z|) per triangle (m,) each, from one gather of the corners: the same bits as
    triangle_areas, triangle_quality and the unit normal's |z| (quality.triangle_kinds).
    engine: "auto" (compiled, cityseam.native, for more than 2,000 triangles when it is built: the
    same arithmetic and bits, on all cores), "native" or "python"."""
    from cityseam import native

    if engine == "native" or (engine == "auto" and len(faces) > 2000 and native.available()):
        return native.measures(vertices, faces)
    corners = triangle_corners(vertices, faces)
    nx, ny, nz = triangle_cross(vertices, faces, corners)
    n = norm3(nx, ny, nz)
    return 0.5 * n, triangle_quality(vertices, faces, corners), np.abs(nz) / np.maximum(n, 1e-300)


def triangle_quality(vertices: np.ndarray, faces: np.ndarray, corners=None) -> np.ndarray:
    """Qt = 2 r_inscribed / R_circumscribed per triangle (m,): 1 for equilateral, 0 for degenerate.

    With side lengths a, b, c: r = A / s and R = abc / (4A), so Qt = 8 A^2 / (s abc)
    = (b+c-a)(c+a-b)(a+b-c) / (abc). corners: triangle_corners(vertices, faces) when known.
    """
    (x0, x1, x2), (y0, y1, y2), (z0, z1, z2) = triangle_corners(vertices, faces) if corners is None else corners
    a = norm3(x1 - x2, y1 - y2, z1 - z2)
    b = norm3(x2 - x0, y2 - y0, z2 - z0)
    c = norm3(x0 - x1, y0 - y1, z0 - z1)
    abc = a * b * c
    with np.errstate(divide="ignore", invalid="ignore"):
        q = (b + c - a) * (c + a - b) * (a + b - c) / abc
    q = np.where(abc > 0, q, 0.0)
    return np.clip(q, 0.0, 1.0)


def low_percentile(x: np.ndarray, pct: float) -> float:
    """np.percentile(x, pct) (linear interpolation), the same bits, for a low pct of a large x
    without partitioning a copy of all of it: the order statistics it interpolates are those of the
    values up to a threshold from a sample. x: any shape, flattened; pct: percent (0-100)."""
    x = np.asarray(x, dtype=float).reshape(-1)
    n = len(x)
    vi = (n - 1) * (pct / 100.0)  # numpy's virtual index; pct / 100 is its np.true_divide(pct, 100)
    k = math.floor(vi)
    if n < 65536 or not 0.0 <= pct <= 20.0 or k + 1 >= n:
        return float(np.percentile(x, pct))
    sample = x[::64]
    j = min(len(sample) - 1, int(len(sample) * pct / 100.0 * 1.25) + 64)
    thr = np.partition(sample, j)[j]
    low = x[x <= thr]
    if len(low) < k + 2 or np.isnan(thr) or np.isnan(x).any():  # too few below it, or NaN: numpy
        return float(np.percentile(x, pct))
    low.partition([k, k + 1])
    a, b = float(low[k]), float(low[k + 1])
    gamma = vi - k
    d = b - a  # numpy's _lerp
    return b - d * (1.0 - gamma) if gamma >= 0.5 else a + d * gamma


def quality_summary(q: np.ndarray) -> dict:
    """The report's Qt statistics: mean, min, p5, count below 0.3 and below 0.1."""
    if len(q) == 0:
        return {"count": 0, "mean": None, "min": None, "p5": None, "below_0_3": 0, "below_0_1": 0}
    return {
        "count": int(len(q)),
        "mean": float(np.mean(q)),
        "min": float(np.min(q)),
        "p5": low_percentile(q, 5.0),
        "below_0_3": int(np.sum(q < 0.3)),
        "below_0_1": int(np.sum(q < 0.1)),
    }
