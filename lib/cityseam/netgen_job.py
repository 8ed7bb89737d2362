"""Netgen work that runs in a child process (see :func:`cityseam.child.run_in_child`).

Only plain arrays go in and out, so that a Netgen crash (or its OpenCASCADE) never reaches the
caller. The parent side is :mod:`cityseam.volume_mesh`.

:func:`mesh_job`
    in:  vertices (n,3) float64 m, faces (m,3) int64 (outward from the fluid), patch (m,) int64;
         params: patch_names, sizes {patch name: h (m)}, max_size, grading, optimize_steps,
         threads, boundary_layers, first_layer, layer_growth, layer_patches.
    out: points (p,3) float64, tets (k,4) int64 positive volume, bfaces (b,3) int64,
         bpatch (b,) int64 into info["patch_names"]; info: timings, counts, Netgen log notes.
:func:`save_vol_job`
    in: points, tets, bfaces, bpatch; params: patch_names, path. Writes a Netgen .vol file.
"""
from __future__ import annotations

import re
import time

import numpy as np

from .child import report_progress

# prism -> 3 tetrahedra so that neighbouring prisms split their shared quads the same way
# (Dompierre et al. 1999): rotate the smallest vertex to position 0, then choose by the diagonals
_PRISM_ROT = np.array([[0, 1, 2, 3, 4, 5], [1, 2, 0, 4, 5, 3], [2, 0, 1, 5, 3, 4],
                       [3, 5, 4, 0, 2, 1], [4, 3, 5, 1, 0, 2], [5, 4, 3, 2, 1, 0]])
_PRISM_A = np.array([[0, 1, 2, 5], [0, 1, 5, 4], [0, 4, 5, 3]])
_PRISM_B = np.array([[0, 1, 2, 4], [0, 4, 2, 5], [0, 4, 5, 3]])


def split_prisms(prisms: np.ndarray) -> np.ndarray:
    """Conforming split of prisms (k,6) (bottom triangle 0-1-2 under 3-4-5) into tets (3k,4), unoriented."""
    if len(prisms) == 0:
        return np.zeros((0, 4), np.int64)
    p = np.asarray(prisms, np.int64)
    rot = _PRISM_ROT[np.argmin(p, axis=1)]
    q = np.take_along_axis(p, rot, axis=1)
    use_a = np.minimum(q[:, 1], q[:, 5]) < np.minimum(q[:, 2], q[:, 4])
    tets = np.where(use_a[:, None, None], q[:, _PRISM_A], q[:, _PRISM_B])
    return tets.reshape(-1, 4)


def _volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    a, b, c, d = (points[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def orient_tets(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Tets (k,4) reordered so that det(b-a, c-a, d-a) > 0."""
    t = np.asarray(tets, np.int64).copy()
    a, b, c, d = (points[t[:, i]] for i in range(4))
    neg = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) < 0
    t[neg] = t[neg][:, [0, 2, 1, 3]]
    return t


def _build(vertices, faces, patch, names):
    """A Netgen surface mesh, one face descriptor (bc name) per patch; returns (mesh, point ids)."""
    from netgen.meshing import Element2D, FaceDescriptor, Mesh, MeshPoint, Pnt

    mesh = Mesh(dim=3)
    pids = [mesh.Add(MeshPoint(Pnt(float(x), float(y), float(z)))) for x, y, z in vertices]
    fds = []
    for k, name in enumerate(names):
        fds.append(mesh.Add(FaceDescriptor(surfnr=k + 1, domin=1, domout=0, bc=k + 1)))
        mesh.SetBCName(k, name)
    for tri, k in zip(faces, patch):
        mesh.Add(Element2D(fds[int(k)], [pids[int(i)] for i in tri]))
    return mesh, pids


def _extract(mesh, names):
    # copy everything at once, keeping the element arrays alive while their NumPy views are read
    # (the views point into Netgen's memory)
    pts = np.array(mesh.Coordinates(), dtype=float, copy=True)
    els3 = mesh.Elements3D()
    el = els3.NumPy()
    nodes = np.array(el["nodes"], dtype=np.int64, copy=True) - 1  # (k, 4..) zero padded -> -1
    del el, els3
    npv = (nodes >= 0).sum(axis=1)
    kinds = {int(n): int(c) for n, c in zip(*np.unique(npv, return_counts=True))}
    unknown = set(kinds) - {4, 6}
    if unknown:
        raise RuntimeError(f"Netgen produced elements with {sorted(unknown)} nodes (only tets and prisms are supported)")
    tets = nodes[npv == 4][:, :4]
    # Netgen's tets are negatively oriented in our convention: swap two nodes of all of them (one
    # rule for all, so that an inverted element stays visible as a negative volume)
    tets = tets[:, [0, 2, 1, 3]]
    prisms = nodes[npv == 6][:, :6]
    tets = np.vstack([tets, orient_tets(pts, split_prisms(prisms))])
    els2 = mesh.Elements2D()
    s = els2.NumPy()
    snodes = np.array(s["nodes"], dtype=np.int64, copy=True) - 1
    sidx = np.array(s["index"], dtype=np.int64, copy=True)  # face descriptor number (1-based)
    del s, els2
    out_names = list(names)
    fd_patch = {}
    for fdn in np.unique(sidx):
        bc = mesh.GetBCName(int(fdn) - 1)
        if bc not in out_names:
            out_names.append(bc)
        fd_patch[int(fdn)] = out_names.index(bc)
    bpatch = np.array([fd_patch[int(i)] for i in sidx], np.int64) if len(sidx) else np.zeros(0, np.int64)
    sn = (snodes >= 0).sum(axis=1)
    if np.any(sn == 4):  # quads of the boundary layers on the side walls: two triangles each
        q = snodes[sn == 4][:, :4]
        qp = bpatch[sn == 4]
        # split along the diagonal through the smallest vertex (matches split_prisms)
        first = np.argmin(q, axis=1)
        q = np.take_along_axis(q, (first[:, None] + np.arange(4)) % 4, axis=1)
        tri = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
        snodes = np.vstack([snodes[sn == 3][:, :3], tri])
        bpatch = np.concatenate([bpatch[sn == 3], qp, qp])
    else:
        snodes = snodes[:, :3]
    return pts, tets, snodes, bpatch, out_names, kinds


def mesh_job(arrays: dict, params: dict) -> dict:
    """Volume-mesh a closed, outward-oriented triangle surface with Netgen (runs in a child process)."""
    import netgen.meshing as nm
    import pyngcore

    t0 = time.perf_counter()
    nm.SetMessageImportance(int(params.get("verbosity", 0)))
    pyngcore.SetNumThreads(int(params.get("threads", 1)))
    V = np.asarray(arrays["vertices"], float)
    F = np.asarray(arrays["faces"], np.int64)
    P = np.asarray(arrays["patch"], np.int64)
    names = list(params["patch_names"])
    report_progress(0.02, f"Netgen: building the surface ({len(F)} triangles)")
    mesh, _ = _build(V, F, P, names)
    mesh.SetMaterial(1, "fluid")
    t_build = time.perf_counter() - t0

    grading = float(params["grading"])
    maxh = float(params["max_size"])
    mesh.CalcLocalH(grading, 1)
    sizes = params.get("sizes", {})
    hv = np.full(len(V), maxh)
    for k, name in enumerate(names):
        h = sizes.get(name)
        if h is None:
            continue
        ids = np.unique(F[P == k])
        hv[ids] = np.minimum(hv[ids], float(h))
    restricted = np.where(hv < maxh)[0]
    for i in restricted:
        x, y, z = V[i]
        mesh.RestrictLocalH(nm.Pnt(float(x), float(y), float(z)), float(hv[i]))
    report_progress(0.1, f"Netgen: size field set ({len(restricted)} points), meshing the volume")
    t1 = time.perf_counter()
    layers = int(params.get("boundary_layers", 0))
    notes = []
    kwargs = {}
    if layers > 0:
        first = float(params["first_layer"])
        growth = float(params.get("layer_growth", 1.2))
        thick = [first * growth ** i for i in range(layers)]
        bl_names = [n for n in names if n in set(params.get("layer_patches", []))]
        side = [n for n in names if n not in bl_names]
        blp = nm.BoundaryLayerParameters(boundary="|".join(re.escape(n) for n in bl_names), thickness=thick,
                                         new_material=params.get("layer_material") or None,
                                         project_boundaries=("|".join(re.escape(n) for n in side) or None) if params.get("layer_project", False) else None)
        kwargs["boundary_layers"] = [blp]
        notes.append(f"{layers} boundary layers ({sum(thick):.3f} m) on {bl_names}")
    mp = nm.MeshingParameters(maxh=maxh, grading=grading, optsteps3d=int(params["optimize_steps"]), **kwargs)
    try:
        with pyngcore.TaskManager():
            mesh.GenerateVolumeMesh(mp)
    except Exception as exc:  # Netgen raises NgException
        what = "with boundary layers " if layers else ""
        raise RuntimeError(f"Netgen volume meshing {what}failed: {exc}") from exc
    t_volume = time.perf_counter() - t1
    if mesh.ne == 0:
        raise RuntimeError("Netgen produced no volume elements (is the surface closed and outward oriented?)")
    report_progress(0.9, f"Netgen: {mesh.ne} volume elements")
    report_progress(0.95, "Netgen: reading the mesh back")
    pts, tets, bfaces, bpatch, out_names, kinds = _extract(mesh, names)
    vol = _volumes(pts, tets)
    if len(vol) and vol.min() <= 1e-9 * np.abs(vol).max():
        # without optimisation Netgen's Delaunay can leave flat slivers: one optimisation pass removes them
        flat = int((vol <= 1e-9 * np.abs(vol).max()).sum())
        with pyngcore.TaskManager():
            mesh.OptimizeVolumeMesh(nm.MeshingParameters(maxh=maxh, grading=grading, optsteps3d=1))
        pts, tets, bfaces, bpatch, out_names, kinds = _extract(mesh, names)
        notes.append(f"{flat} flat tetrahedra removed by one extra optimisation pass")
    if layers > 0:
        a, b, c, d = (pts[tets[:, i]] for i in range(4))
        filled = float(np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a).sum() / 6.0)
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        want = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
        if filled < want * (1 - 1e-6):
            raise RuntimeError(f"Netgen boundary layers failed: the layers were made ({kinds.get(6, 0)} prisms) but "
                               f"the rest of the domain was not meshed ({filled:.0f} of {want:.0f} m^3); Netgen "
                               "6.2 cannot close the layers where they meet the side walls. "
                               "Set [mesh] boundary_layers = 0")
    return {
        "points": pts, "tets": tets, "bfaces": bfaces, "bpatch": bpatch,
        "info": {"patch_names": out_names, "element_kinds": kinds, "notes": notes,
                 "seconds": {"build": t_build, "volume": t_volume,
                             "total": time.perf_counter() - t0}},
    }


def save_vol_job(arrays: dict, params: dict) -> dict:
    """Write points/tets/bfaces/bpatch as a Netgen .vol file at params["path"] (runs in a child)."""
    from netgen.meshing import Element3D

    names = list(params["patch_names"])
    pts = np.asarray(arrays["points"], float)
    mesh, pids = _build(pts, np.asarray(arrays["bfaces"], np.int64), np.asarray(arrays["bpatch"], np.int64), names)
    # Netgen's tets are negatively oriented in our convention: swap two nodes
    for t in np.asarray(arrays["tets"], np.int64):
        mesh.Add(Element3D(1, [pids[int(t[0])], pids[int(t[2])], pids[int(t[1])], pids[int(t[3])]]))
    mesh.SetMaterial(1, "fluid")
    mesh.Save(params["path"])
    return {"info": {"points": len(pts), "tets": int(len(arrays["tets"]))}}
