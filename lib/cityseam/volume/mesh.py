"""The tetrahedral volume mesh of the closed CFD domain (parent side; the mesher runs in a child process).

Stage: ... -> domain -> **volume mesh** -> export.

Two engines behind one interface, chosen by ``[mesh] engine``: "netgen" (:mod:`cityseam.volume.netgen_job`)
and "gmsh", Gmsh's HXT (:mod:`cityseam.volume.gmsh_job`). Each runs in its own child process, so that a
mesher crash (or Netgen's OpenCASCADE, or Gmsh's global state) never reaches FreeCAD or the CLI.

The closed boundary (see :func:`cityseam.domain.close_domain`) is handed to the engine unchanged:
its triangles become the mesh's boundary faces, one Netgen face descriptor (with its bc name) or
one Gmsh discrete surface per patch. The size field grows from the surface triangles with the
bounded growth ``grading``, limited to ``building_size`` near buildings and ``terrain_size`` near
the terrain, and bounded by ``max_size`` (Netgen: its local mesh size restricted at the building
and terrain vertices; Gmsh: a background field h + grading * distance to those patches).
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.child import run_in_child, temp_prefix
from cityseam.core.geometry import TET_FACES
from cityseam.core.model import CancelToken, CitySeamError, Surface, no_progress
from cityseam.core.registry import Registry, module_check
from cityseam.domain import patch_type, verify_closed

_EDGE_PAIRS = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
HIST_BINS = [0, 5, 10, 15, 20, 30, 40, 50, 60, 70.6]
MESH_ENGINES = Registry("volume-mesh engine")
"""[mesh] engine (besides "auto", see :func:`resolve_engine`): name ->
``fn(closed, cfg_mesh, domain_volume, workdir, progress, cancel, timeout, source) -> VolumeMesh``. Each runs its
mesher in a child process; an engine is available when its module can be found (it is never imported here)."""
MESH_ENGINES.register("gmsh", "cityseam.volume.mesh:_mesh_gmsh", available=module_check("gmsh", "pip install gmsh"))
MESH_ENGINES.register("netgen", "cityseam.volume.mesh:_mesh_netgen",
                      available=module_check("netgen", "pip install netgen-mesher"))
# hex-dominant meshes by OpenFOAM's snappyHexMesh (MPI with [mesh] processors > 1); returns a FoamMesh
MESH_ENGINES.register("snappy", "cityseam.volume.snappy:mesh_snappy",
                      available=lambda: __import__("cityseam.volume.snappy", fromlist=["x"]).foam_available())
ENGINES = ("auto", *MESH_ENGINES.names())
AUTO_WHY = {"gmsh": "engine auto: Gmsh HXT (on the OKC benchmark 4-6x faster than Netgen and min dihedral >= 10 deg; "
                    "bench/README.md)",
            "netgen": "engine auto: Netgen (boundary_layers > 0: only Netgen makes prism layers)"}


def resolve_engine(cfg_mesh: dict) -> str:
    """The mesher that runs for a [mesh] section: "auto" is Gmsh, or Netgen when boundary layers are asked for."""
    engine = cfg_mesh.get("engine", "auto")
    if engine == "auto":
        return "netgen" if int(cfg_mesh.get("boundary_layers", 0)) > 0 else "gmsh"
    return engine
# Gmsh quality settings, as measured on OKC (bench/README.md): HXT's optimisation threshold, Gmsh's
# Relocate3D pass, and the sliver repair below this dihedral angle (deg)
GMSH_QUALITY = {"optimize_threshold": 0.3, "relocate": True, "repair_below": 10.0}


@dataclass
class VolumeMesh:
    """A tetrahedral mesh with named boundary patches.

    points (n,3) float64 m; tets (k,4) int64, positive volume (det(b-a, c-a, d-a) > 0);
    bfaces (m,3) int64 boundary triangles, outward from the fluid; bpatch (m,) int64 into
    patch_names; patch_types: name -> "wall" | "patch" | "symmetry".
    """

    points: np.ndarray
    tets: np.ndarray
    bfaces: np.ndarray
    bpatch: np.ndarray
    patch_names: list[str]
    patch_types: dict
    info: dict = field(default_factory=dict)

    def volumes(self) -> np.ndarray:
        """Tet volumes (k,) m^3."""
        return tet_volumes(self.points, self.tets)

    def report(self) -> dict:
        q = tet_quality(self.points, self.tets)
        counts = np.bincount(self.bpatch, minlength=len(self.patch_names))
        return {
            "tetrahedra": int(len(self.tets)),
            "points": int(len(self.points)),
            "patches": {n: int(counts[i]) for i, n in enumerate(self.patch_names)},
            "patch_types": dict(self.patch_types),
            "volume_m3": float(self.volumes().sum()),
            "quality": q,
            **({"engine": self.info["engine"]} if "engine" in self.info else {}),
            **({"mesher": self.info} if self.info else {}),
        }


def tet_volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volumes (k,) m^3 of tets (k,4)."""
    a, b, c, d = (points[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def tet_dihedrals(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """The 6 dihedral angles (k,6) in degrees of each tet."""
    p = [points[tets[:, i]] for i in range(4)]
    normals = []
    for f in TET_FACES:  # outward normals (unit) of faces opposite vertex 0..3
        n = np.cross(p[f[1]] - p[f[0]], p[f[2]] - p[f[0]])
        normals.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300))
    out = np.empty((len(tets), 6))
    for k, (i, j) in enumerate(_EDGE_PAIRS):  # the edge opposite faces i and j... any pair shares an edge
        cosang = np.einsum("ij,ij->i", normals[i], normals[j])
        out[:, k] = 180.0 - np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    return out


def tet_aspect(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Normalised radius ratio R / (3 r) per tet (k,): 1 for the regular tet, large for slivers."""
    a = points[tets[:, 0]]
    u, v, w = (points[tets[:, i]] - a for i in (1, 2, 3))
    vol6 = np.einsum("ij,ij->i", u, np.cross(v, w))
    num = (np.einsum("ij,ij->i", u, u)[:, None] * np.cross(v, w) + np.einsum("ij,ij->i", v, v)[:, None] * np.cross(w, u)
           + np.einsum("ij,ij->i", w, w)[:, None] * np.cross(u, v))
    with np.errstate(divide="ignore", invalid="ignore"):
        R = np.linalg.norm(num, axis=1) / (2 * np.abs(vol6))
        p = [points[tets[:, i]] for i in range(4)]
        area = sum(0.5 * np.linalg.norm(np.cross(p[f[1]] - p[f[0]], p[f[2]] - p[f[0]]), axis=1) for f in TET_FACES)
        r = 0.5 * np.abs(vol6) / area
        q = R / (3 * r)
    return np.where(np.isfinite(q), q, np.inf)


def tet_quality(points: np.ndarray, tets: np.ndarray) -> dict:
    """The report's quality figures: min/mean dihedral (deg), max aspect, histogram of per-tet min dihedral."""
    if len(tets) == 0:
        return {"min_dihedral_deg": None, "mean_dihedral_deg": None, "max_aspect": None, "histogram": {}}
    dih = tet_dihedrals(points, tets)
    mind = dih.min(axis=1)
    hist, edges = np.histogram(mind, bins=HIST_BINS)
    return {
        "min_dihedral_deg": float(mind.min()),
        "mean_dihedral_deg": float(dih.mean()),
        "max_dihedral_deg": float(dih.max()),
        "max_aspect": float(tet_aspect(points, tets).max()),
        "histogram": {f"{edges[i]:g}-{edges[i + 1]:g}": int(h) for i, h in enumerate(hist)},
    }


def _sizes(names: list[str], cfg_mesh: dict) -> dict:
    sizes = {}
    for n in names:
        if n == "terrain":
            sizes[n] = float(cfg_mesh["terrain_size"])
        elif n == "buildings" or n.startswith("building_"):
            sizes[n] = float(cfg_mesh["building_size"])
    return sizes


def mesh_volume(closed: Surface, cfg_mesh: dict, workdir: Optional[str] = None, progress=no_progress,
                cancel: Optional[CancelToken] = None, timeout: Optional[float] = None,
                source: str = "[mesh]") -> VolumeMesh:
    """Tetrahedralise the fluid inside a closed, outward-oriented boundary (cfg_mesh = the [mesh] section).

    Runs the ``engine`` ("auto": see :func:`resolve_engine`; "gmsh"; "netgen": :data:`MESH_ENGINES`) in a child
    process (``workdir`` holds its exchange files; a temporary folder if None). Raises CitySeamError when the
    boundary is not closed, the engine's module is not installed or the mesher fails, Cancelled on cancel.
    """
    asked = cfg_mesh.get("engine", "auto")
    if asked not in ENGINES:
        raise CitySeamError(f"{source} engine = {asked!r}: allowed are {sorted(ENGINES)}")
    engine = resolve_engine(cfg_mesh)
    domain_volume = verify_closed(closed, source)
    try:
        vm = MESH_ENGINES.lookup(engine)(closed, cfg_mesh, domain_volume, workdir, progress, cancel, timeout,
                                         source)
    except CitySeamError as exc:
        other = _fallback_engine(asked, engine, cfg_mesh)
        if other is None:
            raise
        # auto: the other engine once, on the same closed boundary (what failed is reported)
        first = str(exc).splitlines()[0]
        progress(f"volume mesh: {engine} failed, trying {other}", 0.0)
        try:
            vm = MESH_ENGINES.lookup(other)(closed, cfg_mesh, domain_volume, workdir, progress, cancel, timeout,
                                            source)
        except CitySeamError as exc2:
            raise CitySeamError(f"{first}\n{str(exc2).splitlines()[0]}") from None
        vm.info["notes"].insert(0, f"engine auto: {engine} failed ({first}); meshed with {other} instead")
        return vm
    if asked == "auto":
        vm.info["notes"].insert(0, AUTO_WHY[engine])
    return vm


def _fallback_engine(asked: str, engine: str, cfg_mesh: dict) -> Optional[str]:
    """The engine to try once when ``engine`` failed: only for engine = "auto", and only where the other
    engine can make the same mesh (Gmsh makes no boundary layers)."""
    if asked != "auto":
        return None
    if engine == "gmsh":
        return "netgen" if MESH_ENGINES.available().get("netgen") is None else None
    if engine == "netgen" and int(cfg_mesh.get("boundary_layers", 0)) == 0:
        return "gmsh" if MESH_ENGINES.available().get("gmsh") is None else None
    return None


def child_failure(label: str, exc: Exception) -> str:
    """What a mesher said when its child failed, without the Python traceback around it: the child's
    last lines that are not traceback frames (at most 6), for a message that names the engine."""
    lines = str(exc).splitlines()
    said = [ln.strip() for ln in lines[1:] if ln.strip() and not ln.startswith(("Traceback", "  File", "    "))]
    head = lines[0] if lines else ""
    head = head.split(":", 1)[-1].strip().rstrip(":")
    return f"{label} volume meshing failed ({head or 'no output'})" + (
        ": " + " | ".join(said[-6:]) if said else "")


@contextlib.contextmanager
def _work_dir(workdir: Optional[str], kind: str):
    """The mesher child's exchange folder: ``workdir`` (made if missing, kept), or a temporary
    cityseam-<kind>-<pid>-* folder removed afterwards."""
    if workdir is not None:
        os.makedirs(workdir, exist_ok=True)
        yield workdir
        return
    wd = tempfile.mkdtemp(prefix=temp_prefix(kind))
    try:
        yield wd
    finally:
        shutil.rmtree(wd, ignore_errors=True)


def _mesh_netgen(closed: Surface, cfg_mesh: dict, domain_volume: float, workdir, progress, cancel, timeout,
                 source: str) -> VolumeMesh:
    """The "netgen" engine: Netgen in a child process (cityseam.volume.netgen_job:mesh_job)."""
    names = list(closed.patch_names)
    walls = [n for n in names if patch_type(n) == "wall"]
    params = {
        "patch_names": names,
        "sizes": _sizes(names, cfg_mesh),
        "max_size": float(cfg_mesh["max_size"]),
        "grading": float(cfg_mesh["grading"]),
        "optimize_steps": int(cfg_mesh.get("optimize_steps", 3)),
        "threads": int(cfg_mesh.get("threads", 1)),
        "boundary_layers": int(cfg_mesh.get("boundary_layers", 0)),
        "first_layer": float(cfg_mesh.get("first_layer", 0.2)),
        "layer_growth": 1.2,
        "layer_patches": walls,
    }
    arrays = {"vertices": np.asarray(closed.vertices, float), "faces": np.asarray(closed.faces, np.int64),
              "patch": np.asarray(closed.patch, np.int64)}
    progress("volume mesh: starting Netgen", 0.0)
    t0 = time.perf_counter()
    notes = []
    with _work_dir(workdir, "netgen") as wd:
        try:
            try:
                out, info = run_in_child("cityseam.volume.netgen_job:mesh_job", arrays, params, progress=progress,
                                         cancel=cancel, timeout=timeout, workdir=wd)
            except CitySeamError as exc:
                # Netgen 6.2.2608 can crash (SIGSEGV) in its multi-threaded volume meshing on large
                # domains; the same input meshes single-threaded, so retry once that way
                if params["threads"] <= 1 or "exit code -" not in str(exc):
                    raise
                notes.append(f"Netgen crashed with {params['threads']} threads ({str(exc).splitlines()[0]}); "
                             "meshed again with 1 thread")
                progress("volume mesh: Netgen crashed, retrying with 1 thread", 0.0)
                params["threads"] = 1
                out, info = run_in_child("cityseam.volume.netgen_job:mesh_job", arrays, params, progress=progress,
                                         cancel=cancel, timeout=timeout, workdir=wd)
        except CitySeamError as exc:
            raise CitySeamError(f"{source}: {child_failure('Netgen', exc)}") from None
    return _checked(out, info, names, notes, params["threads"], domain_volume, t0, "Netgen", source, progress)


def _checked(out: dict, info: dict, names: list[str], notes: list[str], threads: int, domain_volume: float,
             t0: float, label: str, source: str, progress) -> VolumeMesh:
    """The VolumeMesh of a child's arrays, after checking positive volumes and volume = domain volume."""
    out_names = info.get("patch_names", names)
    vm = VolumeMesh(points=out["points"], tets=out["tets"].astype(np.int64), bfaces=out["bfaces"].astype(np.int64),
                    bpatch=out["bpatch"].astype(np.int64), patch_names=out_names,
                    patch_types={n: patch_type(n) for n in out_names},
                    info={"engine": label.lower(), "seconds": info.get("seconds", {}),
                          "wall_seconds": time.perf_counter() - t0,
                          "element_kinds": info.get("element_kinds", {}), "notes": notes + info.get("notes", []),
                          "threads": threads,
                          "domain_volume_m3": domain_volume,
                          **({"repaired": info["repaired"]} if "repaired" in info else {}),
                          **({"layers": info["layers"]} if info.get("layers") else {})})
    vol = vm.volumes()
    if len(vol) == 0 or vol.min() <= 0:
        raise CitySeamError(f"{source}: {label} returned {int((vol <= 0).sum())} inverted or flat tetrahedra "
                            f"(smallest volume {vol.min():.3g} m^3)")
    err = abs(vol.sum() - domain_volume) / domain_volume
    if err > 1e-6:
        raise CitySeamError(f"{source}: the volume mesh fills {vol.sum():.1f} m^3 of a {domain_volume:.1f} m^3 "
                            f"domain: {label} lost part of the domain")
    progress("volume mesh: done", 1.0)
    return vm


def _mesh_gmsh(closed: Surface, cfg_mesh: dict, domain_volume: float, workdir, progress, cancel, timeout,
               source: str) -> VolumeMesh:
    """The "gmsh" engine: Gmsh's HXT in a child process (cityseam.volume.gmsh_job:mesh_job)."""
    if int(cfg_mesh.get("boundary_layers", 0)) > 0:
        raise CitySeamError(f"{source} boundary_layers = {cfg_mesh['boundary_layers']}: the gmsh engine makes no "
                            "boundary layers; set boundary_layers = 0 or engine = \"netgen\"")
    names = list(closed.patch_names)
    params = {
        "patch_names": names,
        "sizes": _sizes(names, cfg_mesh),
        "max_size": float(cfg_mesh["max_size"]),
        "grading": float(cfg_mesh["grading"]),
        "threads": int(cfg_mesh.get("threads", 1)),
        # tuning knobs for the benchmark (not [mesh] keys): gmsh_<name> overrides GMSH_QUALITY[name]
        **{k: cfg_mesh.get(f"gmsh_{k}", v) for k, v in GMSH_QUALITY.items()},
    }
    arrays = {"vertices": np.asarray(closed.vertices, float), "faces": np.asarray(closed.faces, np.int64),
              "patch": np.asarray(closed.patch, np.int64)}
    progress("volume mesh: starting Gmsh (HXT)", 0.0)
    t0 = time.perf_counter()
    with _work_dir(workdir, "gmsh") as wd:
        try:
            out, info = run_in_child("cityseam.volume.gmsh_job:mesh_job", arrays, params, progress=progress,
                                     cancel=cancel, timeout=timeout, workdir=wd)
        except CitySeamError as exc:
            raise CitySeamError(f"{source}: {child_failure('Gmsh', exc)}") from None
    return _checked(out, info, names, [], params["threads"], domain_volume, t0, "Gmsh", source, progress)
