"""Library surfaces (cityseam.core.model.Surface) as FreeCAD meshes coloured by patch."""
import numpy as np

# patch name -> RGB (0..1); anything else takes the next colour of PALETTE
PATCH_COLORS = {
    "ground": (0.55, 0.66, 0.42), "terrain": (0.55, 0.66, 0.42),
    "buildings": (0.80, 0.78, 0.74), "building": (0.80, 0.78, 0.74),
    "inlet": (0.25, 0.45, 0.85), "outlet": (0.85, 0.30, 0.25),
    "side_left": (0.80, 0.80, 0.86), "side_right": (0.72, 0.72, 0.80), "sides": (0.78, 0.78, 0.84),
    "top": (0.90, 0.92, 0.97),
}
PALETTE = [(0.90, 0.62, 0.20), (0.55, 0.35, 0.65), (0.20, 0.65, 0.65), (0.75, 0.55, 0.45),
           (0.45, 0.55, 0.25), (0.85, 0.45, 0.65)]


def patch_color(name: str, index: int) -> tuple:
    if name in PATCH_COLORS:
        return PATCH_COLORS[name]
    if name.startswith("building"):
        return PATCH_COLORS["buildings"]
    return PALETTE[index % len(PALETTE)]


def surface_to_mesh(surface):
    """(Mesh.Mesh, face colours list, {patch: face count}) with faces sorted by patch; the mesh
    is in FreeCAD's millimetres (base.MODEL_SCALE).

    surface.vertices (n,3) m, faces (m,3) int64 outward, patch (m,) int64 into patch_names.
    """
    import Mesh

    patch = np.asarray(surface.patch, dtype=np.int64)
    order = np.argsort(patch, kind="stable")
    faces = np.asarray(surface.faces, dtype=np.int64)[order]
    patch = patch[order]
    from .base import MODEL_SCALE

    tris = MODEL_SCALE * np.asarray(surface.vertices, dtype=float)[faces].reshape(-1, 3)
    mesh = Mesh.Mesh(tris.tolist())
    colors, counts = [], {}
    names = list(surface.patch_names)
    table = [patch_color(n, i) for i, n in enumerate(names)]
    for pid in patch.tolist():
        colors.append(table[pid])
    for pid, n in zip(*np.unique(patch, return_counts=True)):
        counts[names[int(pid)]] = int(n)
    return mesh, colors, counts


def surface_facts(surface) -> dict:
    """Watertightness, orientation, volume and triangle quality of a library surface."""
    from cityseam.core import geometry

    faces = np.asarray(surface.faces, dtype=np.int64)
    verts = np.asarray(surface.vertices, dtype=float)
    facts = {
        "vertices": int(len(verts)), "triangles": int(len(faces)),
        "watertight": bool(geometry.is_watertight(faces)),
        "oriented": bool(geometry.is_consistently_oriented(faces)),
        "open_edges": int(len(geometry.boundary_edges(faces))),
    }
    if facts["watertight"]:
        facts["volume_m3"] = float(geometry.signed_volume(verts, faces))
    try:
        facts["quality"] = geometry.quality_summary(geometry.triangle_quality(verts, faces))
    except Exception:  # quality is informative only
        pass
    return facts


MESH_OUTPUTS = (
    ("App::PropertyStringList", "PatchNames", "patch of each face range (faces are sorted by patch)"),
    ("App::PropertyIntegerList", "PatchCounts", "number of faces of each patch, in PatchNames order"),
    ("App::PropertyColorList", "FaceColors", "colour of each face by patch (the view shows it with Coloring)"),
    ("App::PropertyBool", "Watertight", "every edge is shared by exactly two faces"),
    ("App::PropertyInteger", "Triangles", "number of triangles"),
)


def prepare_surface(surface):
    """(mesh, colors, counts, facts) of a library Surface (worker thread)."""
    return surface_to_mesh(surface) + (surface_facts(surface),)


def apply_surface(obj, surface, prepared=None) -> dict:
    """Set obj.Mesh, the patch properties and colours from a library Surface; returns the facts."""
    mesh, colors, counts, facts = prepared or prepare_surface(surface)
    facts = dict(facts)
    obj.Mesh = mesh
    obj.PatchNames = list(counts)
    obj.PatchCounts = list(counts.values())
    obj.FaceColors = colors
    obj.Watertight = facts["watertight"]
    obj.Triangles = facts["triangles"]
    facts["patches"] = counts
    return facts
