"""Volume mesh: tetrahedra filling the closed domain (pipeline.stage_volume_mesh, Netgen in a child process).

FemMesh: the tetrahedra plus the boundary triangles, one mesh group per patch (inlet, outlet,
sides, top, ground, buildings); the view colours the boundary faces by patch.
"""
import shutil
import tempfile

import numpy as np

from . import base, meshutil


def to_fem_mesh(vmesh):
    """A Fem.FemMesh of a library VolumeMesh (nodes in FreeCAD's millimetres).

    vmesh.points (n,3) m; tets (k,4) int64 0-based; bfaces (b,3) int64; bpatch (b,) into patch_names.
    Returns (FemMesh, {patch: [face element ids]}).
    """
    import Fem

    fm = Fem.FemMesh()
    pts = base.MODEL_SCALE * np.asarray(vmesh.points, dtype=float)  # FreeCAD's millimetres
    for i, (x, y, z) in enumerate(pts.tolist()):
        fm.addNode(x, y, z, i + 1)
    # SMESH orders a tet's nodes the other way round from the library (positive det(b-a, c-a, d-a)):
    # swapping two nodes keeps its faces facing outwards in the view
    for t in (np.asarray(vmesh.tets, dtype=np.int64)[:, SMESH_ORDER] + 1).tolist():
        fm.addVolume(t)
    groups = {}
    names = list(vmesh.patch_names)
    bpatch = np.asarray(vmesh.bpatch, dtype=np.int64)
    for f, pid in zip((np.asarray(vmesh.bfaces, dtype=np.int64) + 1).tolist(), bpatch.tolist()):
        eid = fm.addFace(f)
        groups.setdefault(names[pid], []).append(eid)
    for name, ids in groups.items():
        gid = fm.addGroup(name, "Face")
        fm.addGroupElements(gid, ids)
    return fm, groups


MAX_COLORED_TETS = 100_000  # above it, colouring (ElementColor) froze the GUI for ~40 s on 580k tets
SMESH_ORDER = [0, 2, 1, 3]  # its own inverse


def boundary_tet_colors(vmesh) -> dict:
    """{tet element id: patch colour} for the tets owning a boundary face (what the view shows).
    Element ids follow :func:`to_fem_mesh` (tets are 1..k). Empty for very large meshes."""
    tets = np.asarray(vmesh.tets, dtype=np.int64)
    if len(tets) > MAX_COLORED_TETS or not len(tets):
        return {}
    faces = np.sort(np.concatenate([tets[:, [0, 1, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 3]],
                                    tets[:, [1, 2, 3]]]), axis=1)
    owner = np.tile(np.arange(len(tets)), 4)
    key = {tuple(f): t for f, t in zip(faces.tolist(), owner.tolist())}
    names = list(vmesh.patch_names)
    table = [meshutil.patch_color(n, i) for i, n in enumerate(names)]
    out = {}
    for f, pid in zip(np.sort(np.asarray(vmesh.bfaces, dtype=np.int64), axis=1).tolist(),
                      np.asarray(vmesh.bpatch).tolist()):
        t = key.get(tuple(f))
        if t is not None:
            out[t + 1] = table[pid]
    return out


def from_fem_mesh(fm):
    """The library VolumeMesh of a FemMesh made by :func:`to_fem_mesh` (after a document reopens);
    the nodes come back in metres to within a rounding of the x 1000 scale (~1e-13 relative)."""
    from cityseam.domain import patch_type
    from cityseam.volume_mesh import VolumeMesh

    node_ids = sorted(fm.Nodes)
    index = {nid: i for i, nid in enumerate(node_ids)}
    nodes = fm.Nodes
    points = np.array([[nodes[n].x, nodes[n].y, nodes[n].z] for n in node_ids], dtype=float) / base.MODEL_SCALE
    tets = np.array([[index[n] for n in fm.getElementNodes(e)] for e in fm.Volumes],
                    dtype=np.int64).reshape(-1, 4)[:, SMESH_ORDER]
    names, bfaces, bpatch = [], [], []
    for gid in fm.Groups:
        if fm.getGroupElementType(gid) != "Face":
            continue
        names.append(fm.getGroupName(gid))
        for e in fm.getGroupElements(gid):
            bfaces.append([index[n] for n in fm.getElementNodes(e)])
            bpatch.append(len(names) - 1)
    if not names or not len(tets):
        raise ValueError("the saved FemMesh has no tetrahedra or no patch groups")
    return VolumeMesh(points=points, tets=tets, bfaces=np.array(bfaces, dtype=np.int64).reshape(-1, 3),
                      bpatch=np.array(bpatch, dtype=np.int64), patch_names=names,
                      patch_types={n: patch_type(n) for n in names})


class VolumeMeshProxy(base.StageProxy):
    Type = "CitySeam::VolumeMesh"
    NOUN = "volume_mesh"
    SECTIONS = ("mesh",)
    READS = ("project", "mesh")
    LINKS = (("ClosedDomain", "the closed domain boundary to fill with tetrahedra", True),)
    OUTPUTS = (
        ("App::PropertyInteger", "Nodes", "mesh nodes"),
        ("App::PropertyInteger", "Tetrahedra", "tetrahedral cells"),
        ("App::PropertyStringList", "PatchNames", "boundary patches"),
        ("App::PropertyIntegerList", "PatchCounts", "boundary faces per patch, in PatchNames order"),
    )

    RESTORABLE = True  # the FemMesh keeps nodes (double precision), tets and patch groups exactly

    def onChanged(self, obj, prop):
        # closing the domain grades its walls with [mesh] max_size and grading: recompute it too
        if "Restore" in obj.State:
            return
        if prop in ("MaxSize", "Grading") and getattr(obj, "ClosedDomain", None) is not None:
            obj.ClosedDomain.touch()

    def restore(self, obj):
        return from_fem_mesh(obj.FemMesh)

    def compute(self, cfg, tol, inputs, progress, cancel):
        (closed,) = inputs
        workdir = tempfile.mkdtemp(prefix="cityseam-mesh-")
        try:
            return base.stage_function("stage_volume_mesh")(cfg, closed, workdir, progress, cancel)
        finally:
            shutil.rmtree(workdir, ignore_errors=True)

    def prepare(self, vmesh):
        return to_fem_mesh(vmesh)

    def apply(self, obj, vmesh):
        fm, groups = self.display(vmesh)
        obj.FemMesh = fm
        obj.Nodes = int(len(vmesh.points))
        obj.Tetrahedra = int(len(vmesh.tets))
        obj.PatchNames = list(groups)
        obj.PatchCounts = [len(v) for v in groups.values()]
        rep = getattr(vmesh, "report", None)
        rep = dict((rep() if callable(rep) else rep) or {})
        rep.update({"nodes": obj.Nodes, "tetrahedra": obj.Tetrahedra,
                    "patches": {k: len(v) for k, v in groups.items()}})
        base.set_report(obj, rep)
        if getattr(obj, "ViewObject", None) is not None:
            colors = boundary_tet_colors(vmesh)
            if colors:
                try:
                    obj.ViewObject.ElementColor = colors
                except Exception:  # colouring is cosmetic
                    pass


def make_volume_mesh(doc, closed, seed=None, name: str = "VolumeMesh"):
    """A tetrahedral VolumeMesh of the closed domain ``closed``."""
    obj = doc.addObject("Fem::FemMeshObjectPython", name)
    VolumeMeshProxy(obj, seed)
    obj.ClosedDomain = closed
    obj.Label = "Volume mesh"
    base.add_to_site(obj, base.find_site(closed))
    base.attach_view_provider(obj, "volume_mesh")
    base.hide(closed)
    return obj
