"""Volume mesh: tetrahedra filling the closed domain (pipeline.stage_volume_mesh, in a child process).

The object is a Mesh feature: it shows the mesh's boundary triangles coloured by patch (inlet,
outlet, sides, top, terrain, buildings), like the surfaces. The tetrahedra are kept exactly in
VolumeData (an .npz file saved inside the .FCStd), so a reopened document exports again without
remeshing. A FreeCAD Fem mesh (tetrahedra plus one face group per patch) is made on request
(CitySeam > Make FEM mesh, :func:`make_fem_mesh`): putting hundreds of thousands of tets into a
FemMesh blocks the GUI for seconds, so it is never done behind the user's back.
"""
import json
import os
import shutil
import tempfile
from types import SimpleNamespace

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


SMESH_ORDER = [0, 2, 1, 3]  # its own inverse


def from_fem_mesh(fm):
    """The library VolumeMesh of a FemMesh made by :func:`to_fem_mesh` (after a document reopens);
    the nodes come back in metres to within a rounding of the x 1000 scale (~1e-13 relative)."""
    from cityseam.domain import patch_type
    from cityseam.volume.mesh import VolumeMesh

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


NPZ_VERSION = 1


def save_npz(vmesh, path: str) -> str:
    """Write a library VolumeMesh to ``path`` (.npz, uncompressed: the .FCStd zip compresses it).

    points (n,3) float64 m; tets (k,4) int32; bfaces (m,3) int32; bpatch (m,) int32; the patch
    names and types and the run info as JSON.
    """
    meta = {"version": NPZ_VERSION, "patch_names": list(vmesh.patch_names),
            "patch_types": dict(vmesh.patch_types), "info": _jsonable(getattr(vmesh, "info", {}) or {})}
    with open(path, "wb") as fh:
        np.savez(fh, points=np.asarray(vmesh.points, dtype=np.float64),
                 tets=np.asarray(vmesh.tets, dtype=np.int32), bfaces=np.asarray(vmesh.bfaces, dtype=np.int32),
                 bpatch=np.asarray(vmesh.bpatch, dtype=np.int32), meta=np.array(json.dumps(meta)))
    return path


def load_npz(path: str):
    """The library VolumeMesh saved by :func:`save_npz` (exactly: same points and cells)."""
    from cityseam.volume.mesh import VolumeMesh

    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("version") != NPZ_VERSION:
            raise ValueError(f"{path}: volume-mesh data version {meta.get('version')}, expected {NPZ_VERSION}")
        return VolumeMesh(points=z["points"].copy(), tets=z["tets"].astype(np.int64),
                          bfaces=z["bfaces"].astype(np.int64), bpatch=z["bpatch"].astype(np.int64),
                          patch_names=list(meta["patch_names"]), patch_types=dict(meta["patch_types"]),
                          info=dict(meta.get("info", {})))


def _jsonable(d):
    return json.loads(json.dumps(d, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def boundary_surface(vmesh, hidden=()):
    """The volume mesh's boundary as a surface-like record, without the faces of the patches named
    in ``hidden`` (what the object shows: the view's HiddenPatches, e.g. the top to see the city)."""
    faces, patch = np.asarray(vmesh.bfaces), np.asarray(vmesh.bpatch)
    gone = [i for i, n in enumerate(vmesh.patch_names) if n in set(hidden or ())]
    if gone:
        keep = ~np.isin(patch, gone)
        faces, patch = faces[keep], patch[keep]
    return SimpleNamespace(vertices=vmesh.points, faces=faces, patch=patch, patch_names=list(vmesh.patch_names))


def _patch_counts(vmesh) -> dict:
    counts = np.bincount(np.asarray(vmesh.bpatch, np.int64), minlength=len(vmesh.patch_names))
    return {n: int(c) for n, c in zip(vmesh.patch_names, counts) if c > 0}


class VolumeMeshProxy(base.StageProxy):
    Type = "CitySeam::VolumeMesh"
    NOUN = "volume_mesh"
    SECTIONS = ("mesh",)
    READS = ("project", "mesh")
    LINKS = (("ClosedDomain", "the closed domain boundary to fill with tetrahedra", True),)
    OUTPUTS = meshutil.MESH_OUTPUTS + (
        ("App::PropertyInteger", "Nodes", "mesh nodes"),
        ("App::PropertyInteger", "Tetrahedra", "tetrahedral cells"),
        ("App::PropertyFileIncluded", "VolumeData",
         "the tetrahedra and boundary patches (.npz, saved in the document; CitySeam > Make FEM mesh "
         "turns them into a Fem mesh)"),
    )

    RESTORABLE = True  # VolumeData keeps nodes (double precision), tets and patches exactly
    hidden = ()  # patches not shown (set by the view provider from its HiddenPatches)

    def onChanged(self, obj, prop):
        # closing the domain grades its walls with [mesh] max_size and grading: recompute it too
        if "Restore" in obj.State:
            return
        if prop in ("MaxSize", "Grading") and getattr(obj, "ClosedDomain", None) is not None:
            obj.ClosedDomain.touch()

    def restore(self, obj):
        path = getattr(obj, "VolumeData", "")
        if path and os.path.isfile(path):
            return load_npz(path)
        if hasattr(obj, "FemMesh"):  # documents of CitySeam 0.1 kept the mesh as a FemMesh
            return from_fem_mesh(obj.FemMesh)
        raise ValueError("the document holds no volume-mesh data (VolumeData is empty): recompute")

    def compute(self, cfg, tol, inputs, progress, cancel):
        (closed,) = inputs
        workdir = tempfile.mkdtemp(prefix="cityseam-mesh-")
        try:
            return base.stage_function("stage_volume_mesh")(cfg, closed, workdir, progress, cancel)
        finally:
            shutil.rmtree(workdir, ignore_errors=True)

    def prepare(self, vmesh):
        """The shown boundary mesh and its colours, the whole boundary's patch counts and facts, and
        the .npz of the tets (worker thread)."""
        fd, path = tempfile.mkstemp(prefix="cityseam-volume-", suffix=".npz")
        os.close(fd)
        save_npz(vmesh, path)
        mesh, colors, _ = meshutil.surface_to_mesh(boundary_surface(vmesh, self.hidden))
        return (mesh, colors, _patch_counts(vmesh), meshutil.surface_facts(boundary_surface(vmesh)), path,
                tuple(self.hidden))

    def show(self, obj, hidden) -> int:
        """Show the boundary without the ``hidden`` patches; returns the faces shown. Only the display
        changes (Mesh and FaceColors are outputs: the object stays up to date, nothing recomputes)."""
        self.hidden = tuple(hidden or ())
        vmesh = self.result()
        if vmesh is None:
            if not getattr(obj, "VolumeData", ""):
                return 0
            vmesh = self.restore(obj)
        mesh, colors, _ = meshutil.surface_to_mesh(boundary_surface(vmesh, self.hidden))
        for name in ("Mesh", "FaceColors"):
            if "Output" not in obj.getPropertyStatus(name):
                obj.setPropertyStatus(name, "Output")
        obj.Mesh = mesh
        obj.FaceColors = colors
        return mesh.CountFacets

    def apply(self, obj, vmesh):
        prepared = self.display(vmesh)
        if prepared[5] != tuple(self.hidden):  # prepared before the view's HiddenPatches changed
            mesh, colors, _ = meshutil.surface_to_mesh(boundary_surface(vmesh, self.hidden))
            prepared = (mesh, colors) + tuple(prepared[2:5]) + (tuple(self.hidden),)
        facts = meshutil.apply_surface(obj, boundary_surface(vmesh), prepared[:4])
        npz = prepared[4]
        if hasattr(obj, "VolumeData"):
            if os.path.abspath(getattr(obj, "VolumeData", "") or "") != os.path.abspath(npz):
                obj.VolumeData = npz  # FreeCAD copies the file into the document
        obj.Nodes = int(len(vmesh.points))
        obj.Tetrahedra = int(len(vmesh.tets))
        rep = getattr(vmesh, "report", None)
        rep = dict((rep() if callable(rep) else rep) or {})
        rep.update({"nodes": obj.Nodes, "tetrahedra": obj.Tetrahedra, "patches": facts["patches"],
                    "boundary": {k: v for k, v in facts.items() if k != "patches"}})
        base.set_report(obj, rep)


def make_volume_mesh(doc, closed, seed=None, name: str = "VolumeMesh"):
    """A tetrahedral VolumeMesh of the closed domain ``closed``."""
    obj = doc.addObject("Mesh::FeaturePython", name)
    VolumeMeshProxy(obj, seed)
    obj.ClosedDomain = closed
    obj.Label = "Volume mesh"
    base.add_to_site(obj, base.find_site(closed))
    base.attach_view_provider(obj, "volume_mesh")
    base.hide(closed)
    return obj


def make_fem_mesh(doc, vm_obj, name: str = "FemMesh"):
    """A Fem::FemMeshObject of ``vm_obj``'s tetrahedra with one face group per patch.

    For the Fem workbench's tools; blocks the GUI for a while on large meshes (seconds per 100k tets)."""
    proxy = vm_obj.Proxy
    vmesh = proxy.result() or proxy.restore(vm_obj)
    fm, groups = to_fem_mesh(vmesh)
    obj = doc.addObject("Fem::FemMeshObject", name)
    obj.addProperty("App::PropertyLink", "CitySeamSource", "CitySeam",
                    "the CitySeam volume mesh this Fem mesh was copied from (it shows under it)")
    obj.CitySeamSource = vm_obj
    obj.FemMesh = fm
    obj.Label = f"{vm_obj.Label} (FEM)"
    # the tree asks the volume mesh's view provider for its children (claimChildren) only when one of
    # its properties changes: bump a hidden output property (8 = Output: the object stays up to date,
    # nothing recomputes) so that the new Fem mesh shows under it
    if "FemMeshes" not in vm_obj.PropertiesList:
        vm_obj.addProperty("App::PropertyInteger", "FemMeshes", "CitySeam", "Fem meshes made from this volume mesh",
                           8 | 4)
    vm_obj.FemMeshes = vm_obj.FemMeshes + 1
    base.hide(vm_obj)
    return obj
