"""A ready-to-run OpenFOAM case (v1912 and later) for the paper's application: neutral ABL flow
over the city with a passive tracer.

Stage: volume mesh -> **OpenFOAM case**. ``write_case(vm, spec, cfg_case, outdir)`` writes
constant/polyMesh (real patch names and types), 0/ (U p k epsilon nut s), constant/ (k-epsilon
RAS, Newtonian air), system/ (simpleFoam, schemes for tetrahedra, a scalarTransport function
object with a point source) and an Allrun script.

Boundary conditions (Richards & Hoxey 1993 log law with kappa = 0.41, Cmu = 0.09):
inlet ``atmBoundaryLayerInlet{Velocity,K,Epsilon}`` with U_ref at z_ref and roughness z0; outlet
fixed pressure; terrain ``nutkAtmRoughWallFunction`` with z0, buildings with z0 = 0.01 m; sides
and top symmetry; a round domain's ``sides`` patch is a freestream boundary (inflow or outflow
depending on the local flux) carrying the log-law profile.

Land cover ([landcover], :mod:`cityseam.landcover`): each class patch terrain_<name> gets its own z0
in 0/nut (``cfg_case["patch_z0"]``). With [case] z0_from = "landcover" (the default) the inlet
profile's z0 is the land cover's upwind of the site (:func:`inlet_z0`): the area-weighted
logarithmic mean, exp(sum A_i ln z0_i / sum A_i), of the ground patches' z0 over their faces whose
centres lie in the upwind third of the domain along the wind (the terrain's z0 is [case] z0). The
log law blends roughness logarithmically (u* ~ 1 / ln(z / z0)), so the log mean is the roughness
of the blend; an arithmetic mean would let a few trees outweigh a lake.

Tree canopies (``cfg_case["patch_canopy"]``: {patch: {height, base, leaf_area_density, drag}}):
a cellZone canopy_<name> per canopy class in constant/polyMesh/cellZones (the cells whose centres
lie over the class's patch, between base and height above it; computed here from the tetrahedra's
centres), and an ``explicitPorositySource`` (DarcyForchheimer) on it in constant/fvOptions. The
canopy drag per unit volume is Cd LAD |U| U (Cd the leaf drag coefficient, LAD the leaf area
density, m^2/m^3); OpenFOAM's DarcyForchheimer source is S = -(mu d + rho |U| f / 2) U, so d = 0
and f = 2 Cd LAD (1/m) in all three directions. No canopy sources of k and epsilon: the
kEpsilon model of v1912 has none built in (they would need a codedSource), so the canopy takes
momentum only.
"""
from __future__ import annotations

import math
import os
import subprocess
from typing import Optional

import numpy as np

from cityseam.core.io_util import atomic_dir, atomic_open
from cityseam.core.model import CitySeamError
from cityseam.export.mesh.openfoam import face_topology, write_polymesh

from .mesh import patch_words

KAPPA, CMU = 0.41, 0.09
BUILDING_Z0 = 0.01
FOAM_BASHRC = ("/usr/share/openfoam/etc/bashrc", "/usr/lib/openfoam/openfoam/etc/bashrc", "/opt/openfoam/etc/bashrc")


def foam_bashrc() -> Optional[str]:
    """The OpenFOAM environment script, or None when OpenFOAM is not installed."""
    env = os.environ.get("CITYSEAM_FOAM_BASHRC")
    for p in ([env] if env else []) + list(FOAM_BASHRC):
        if p and os.path.exists(p):
            return p
    return None


def foam_run(command: str, case_dir: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run an OpenFOAM command line in ``case_dir`` inside bash with OpenFOAM's environment."""
    rc = foam_bashrc()
    if rc is None:
        raise CitySeamError("OpenFOAM is not installed (no etc/bashrc found; Debian package 'openfoam')")
    script = f"source {rc} >/dev/null 2>&1; {command}"
    return subprocess.run(["bash", "-c", script], cwd=case_dir, capture_output=True, text=True, timeout=timeout)


def _header(cls: str, obj: str, location: str) -> str:
    return ("FoamFile\n{\n    version     2.0;\n    format      ascii;\n"
            f"    class       {cls};\n    location    \"{location}\";\n    object      {obj};\n}}\n\n")


def log_law(z_above: np.ndarray, u_ref: float, z_ref: float, z0: float):
    """(U, k, epsilon) of the neutral log-law profile at heights above the ground (m)."""
    ustar = KAPPA * u_ref / math.log((z_ref + z0) / z0)
    zz = np.maximum(np.asarray(z_above, float), 0.0) + z0
    return ustar / KAPPA * np.log(zz / z0), np.full_like(zz, ustar ** 2 / math.sqrt(CMU)), ustar ** 3 / (KAPPA * zz)


def _nonuniform(values: np.ndarray, vector: bool) -> str:
    if vector:
        body = "\n".join(f"({v[0]:.6g} {v[1]:.6g} {v[2]:.6g})" for v in values)
        return f"nonuniform List<vector>\n{len(values)}\n(\n{body}\n)"
    body = "\n".join(f"{v:.6g}" for v in values)
    return f"nonuniform List<scalar>\n{len(values)}\n(\n{body}\n)"


def _source_point(vm, spec, cfg_case: dict, frame) -> np.ndarray:
    src = list(cfg_case.get("source") or [])
    if src:
        p = np.array(src, float)
        if frame is not None:
            p[:2] -= np.asarray(frame.origin, float)
        return p
    w = spec.wind
    n = np.array([-w[1], w[0]])
    a0, a1 = spec.building_extent["along"]
    c0, c1 = spec.building_extent["across"]
    xy = (a0 - 0.1 * (a1 - a0) - 0.25 * spec.H) * w + 0.5 * (c0 + c1) * n
    ti = vm.patch_names.index("terrain") if "terrain" in vm.patch_names else None
    ids = np.unique(vm.bfaces[vm.bpatch == ti]) if ti is not None else np.arange(len(vm.points))
    near = ids[np.argmin(np.linalg.norm(vm.points[ids, :2] - xy, axis=1))]
    return np.array([xy[0], xy[1], vm.points[near, 2] + 2.0])


def write_case(vm, spec, cfg_case: dict, outdir: str, frame=None) -> str:
    """Write the case folder ``outdir`` (replaced as a whole); return its path.

    cfg_case: the [case] section (u_ref, z_ref, z0, source [x, y, z] in the target CRS or [],
    iterations, processors). ``frame`` converts the source point to the local frame (None: already local).
    With [mesh] cells = "poly" (``vm.poly``, :mod:`cityseam.export.polydual`) the case gets the polyhedral dual.
    """
    if getattr(vm, "poly", None) is not None:
        vm = vm.poly
    with atomic_dir(outdir) as tmp:
        if getattr(vm, "polymesh_dir", None):  # a snappy FoamMesh: its polyMesh as snappyHexMesh wrote it
            import shutil
            shutil.copytree(vm.polymesh_dir, os.path.join(tmp, "constant", "polyMesh"))
        else:
            write_polymesh(vm, os.path.join(tmp, "constant", "polyMesh"))
        write_case_setup(vm, spec, cfg_case, tmp, frame)
    return outdir


def write_case_setup(vm, spec, cfg_case: dict, case_dir: str, frame=None) -> None:
    """Write everything of a case but constant/polyMesh into the folder ``case_dir``, for the wind of ``spec``.

    0/ (U p k epsilon nut s: the log-law inlet or, on a round domain's ``sides``, the freestream
    profile along ``spec.wind``), constant/ (transport, turbulence), system/ (controlDict with the
    tracer, fvSchemes, fvSolution with residualControl, decomposeParDict when [case] processors > 1),
    Allrun and an empty case.foam. A wind study calls it once per direction on one mesh. With
    ``vm.poly`` ([mesh] cells = "poly") the boundary conditions are those of the polyhedral dual's faces.
    """
    if getattr(vm, "poly", None) is not None:
        vm = vm.poly
    u_ref, z_ref, z0 = float(cfg_case["u_ref"]), float(cfg_case["z_ref"]), float(cfg_case["z0"])
    iters = int(cfg_case.get("iterations", 500))
    patch_z0 = dict(cfg_case.get("patch_z0") or {})  # {patch name: z0 (m)}: the land-cover classes
    words = patch_words(vm.patch_names)
    w = np.round(spec.wind, 12) + 0.0  # no 1e-17 components, no -0
    flow = np.array([w[0], w[1], 0.0])
    pts = np.asarray(vm.points, float)
    z0_wall = z0  # the terrain patch's, [case] z0
    z0_note = ""
    if patch_z0 and cfg_case.get("z0_from", "landcover") == "landcover":
        z0, share = inlet_z0(vm, flow, z0, patch_z0)
        z0_note = ("        // z0: the land cover's upwind (area-weighted log mean over the upwind third: "
                   + ", ".join(f"{n} {100 * f:.0f}%" for n, f in share.items()) + ")\n")
    canopies = dict(cfg_case.get("patch_canopy") or {})
    zones = canopy_zones(vm, canopies) if canopies else {}
    z_ground = spec.z_flat if spec.z_flat is not None else float(
        pts[np.unique(vm.bfaces[vm.bpatch == vm.patch_names.index("terrain")]), 2].min()
        if "terrain" in vm.patch_names else pts[:, 2].min())
    source = _source_point(vm, spec, cfg_case, frame)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if np.any(source < lo) or np.any(source > hi):
        raise CitySeamError(f"[case] source = {cfg_case.get('source')}: the release point "
                            f"{source.round(2).tolist()} (local frame) is outside the domain")
    topo = vm.face_topology() if getattr(vm, "polymesh_dir", None) else face_topology(vm)
    abl = z0_note + (f"        flowDir         ({flow[0]:.9g} {flow[1]:.9g} 0);\n        zDir            (0 0 1);\n"
           f"        Uref            {u_ref:g};\n        Zref            {z_ref:g};\n"
           f"        z0              uniform {z0:g};\n        zGround         uniform {z_ground:.6g};\n")

    def bc(field: str, name: str, i: int) -> str:
        ptype = vm.patch_types.get(name, "patch")
        if ptype == "symmetry":
            return "        type            symmetry;\n"
        if ptype == "wall":  # [case] z0 on the terrain, a land-cover class's own on its patch (patch_z0)
            zz = patch_z0.get(name, z0_wall if name == "terrain" else BUILDING_Z0)
            return {
                "U": "        type            noSlip;\n",
                "p": "        type            zeroGradient;\n",
                "k": "        type            kqRWallFunction;\n        value           uniform 0.1;\n",
                "epsilon": "        type            epsilonWallFunction;\n        value           uniform 0.01;\n",
                "nut": f"        type            nutkAtmRoughWallFunction;\n        z0              uniform {zz:g};\n"
                       "        value           uniform 0;\n",
                "s": "        type            zeroGradient;\n",
            }[field]
        if name == "inlet":
            return {
                "U": "        type            atmBoundaryLayerInletVelocity;\n" + abl + "        value           uniform (0 0 0);\n",
                "k": "        type            atmBoundaryLayerInletK;\n" + abl + "        value           uniform 0.1;\n",
                "epsilon": "        type            atmBoundaryLayerInletEpsilon;\n" + abl + "        value           uniform 0.01;\n",
                "p": "        type            zeroGradient;\n",
                "nut": "        type            calculated;\n        value           uniform 0;\n",
                "s": "        type            fixedValue;\n        value           uniform 0;\n",
            }[field]
        if name == "outlet":
            return {
                "U": "        type            inletOutlet;\n        inletValue      uniform (0 0 0);\n        value           uniform (0 0 0);\n",
                "p": "        type            fixedValue;\n        value           uniform 0;\n",
                "k": "        type            inletOutlet;\n        inletValue      uniform 0.1;\n        value           uniform 0.1;\n",
                "epsilon": "        type            inletOutlet;\n        inletValue      uniform 0.01;\n        value           uniform 0.01;\n",
                "nut": "        type            calculated;\n        value           uniform 0;\n",
                "s": "        type            inletOutlet;\n        inletValue      uniform 0;\n        value           uniform 0;\n",
            }[field]
        # a free boundary (round domain sides): freestream with the log-law profile per face
        s0, cnt = int(topo["patch_start"][i]), int(topo["patch_count"][i])
        cen = topo["centres"][s0:s0 + cnt] if "centres" in topo else pts[topo["faces"][s0:s0 + cnt]].mean(axis=1)
        U, k, eps = log_law(cen[:, 2] - z_ground, u_ref, z_ref, z0)
        if field == "U":
            val = _nonuniform(U[:, None] * flow[None, :], True)
            return f"        type            freestreamVelocity;\n        freestreamValue {val};\n        value           {val};\n"
        if field == "p":
            return "        type            freestreamPressure;\n        freestreamValue uniform 0;\n        value           uniform 0;\n"
        if field in ("k", "epsilon"):
            val = _nonuniform(k if field == "k" else eps, False)
            return f"        type            inletOutlet;\n        inletValue      {val};\n        value           {val};\n"
        if field == "nut":
            return "        type            calculated;\n        value           uniform 0;\n"
        return "        type            inletOutlet;\n        inletValue      uniform 0;\n        value           uniform 0;\n"

    U_i, k_i, e_i = log_law(np.array([z_ref]), u_ref, z_ref, z0)
    fields = {
        "U": ("volVectorField", "[0 1 -1 0 0 0 0]", f"uniform ({U_i[0] * flow[0]:.6g} {U_i[0] * flow[1]:.6g} 0)"),
        "p": ("volScalarField", "[0 2 -2 0 0 0 0]", "uniform 0"),
        "k": ("volScalarField", "[0 2 -2 0 0 0 0]", f"uniform {k_i[0]:.6g}"),
        "epsilon": ("volScalarField", "[0 2 -3 0 0 0 0]", f"uniform {e_i[0]:.6g}"),
        "nut": ("volScalarField", "[0 2 -1 0 0 0 0]", "uniform 0"),
        "s": ("volScalarField", "[0 0 0 0 0 0 0]", "uniform 0"),
    }
    tmp = case_dir
    for field, (cls, dims, internal) in fields.items():
        patches = "".join(f"    {words[i]}\n    {{\n{bc(field, n, i)}    }}\n"
                          for i, n in enumerate(vm.patch_names) if topo["patch_count"][i] > 0)
        with atomic_open(os.path.join(tmp, "0", field), "w") as fh:
            fh.write(_header(cls, field, "0"))
            fh.write(f"dimensions      {dims};\n\ninternalField   {internal};\n\nboundaryField\n{{\n{patches}}}\n")
    _write_dict(tmp, "constant", "transportProperties", "transportModel  Newtonian;\n\nnu              1.5e-05;\n")
    _write_dict(tmp, "constant", "turbulenceProperties",
                "simulationType  RAS;\n\nRAS\n{\n    RASModel        kEpsilon;\n    turbulence      on;\n"
                "    printCoeffs     on;\n    kEpsilonCoeffs\n    {\n        Cmu         0.09;\n"
                "        C1          1.44;\n        C2          1.92;\n        sigmak      1.0;\n"
                "        sigmaEps    1.11;\n    }\n}\n")
    _write_dict(tmp, "system", "controlDict", _control_dict(iters, source))
    if zones:
        _write_canopies(tmp, zones, canopies)
    _write_dict(tmp, "system", "fvSchemes", FV_SCHEMES)
    _write_dict(tmp, "system", "fvSolution", FV_SOLUTION)
    nproc = int(cfg_case.get("processors", 1))
    if nproc > 1:
        _write_dict(tmp, "system", "decomposeParDict",
                    f"numberOfSubdomains {nproc};\n\nmethod          scotch;\n\n"
                    "// used by Allrun when this OpenFOAM build has no scotch (Debian's ships a stub)\n"
                    f"hierarchicalCoeffs\n{{\n    n               ({nproc} 1 1);\n    delta           0.001;\n"
                    "    order           xyz;\n}\n")
    with atomic_open(os.path.join(tmp, "Allrun"), "w") as fh:
        fh.write(allrun(nproc))
    os.chmod(os.path.join(tmp, "Allrun"), 0o755)
    with atomic_open(os.path.join(tmp, "case.foam"), "w") as fh:
        fh.write("")


def ground_patches(vm, z0: float, patch_z0: dict) -> dict:
    """{patch id: z0 (m)} of the ground's wall patches: terrain ([case] z0) and the class patches."""
    return {i: (z0 if n == "terrain" else float(patch_z0[n])) for i, n in enumerate(vm.patch_names)
            if n == "terrain" or n in patch_z0}


def inlet_z0(vm, flow: np.ndarray, z0: float, patch_z0: dict) -> tuple[float, dict]:
    """The inlet profile's z0 (m) from the land cover upwind, and each ground patch's share of the
    area it was taken over: the area-weighted logarithmic mean of the ground patches' z0 (terrain:
    ``z0``, the classes: ``patch_z0``) over their boundary faces whose centres lie in the upwind third
    of the domain along ``flow`` (3,) (the domain's extent along the wind from all its points).
    Returns ``z0`` itself when no ground face lies there."""
    pts = np.asarray(vm.points, float)
    ground = ground_patches(vm, z0, patch_z0)
    F, P = np.asarray(vm.bfaces), np.asarray(vm.bpatch)
    on = np.isin(P, list(ground))
    T = pts[F[on]]
    c = T.mean(axis=1) @ flow
    along = pts @ flow
    lo = float(along.min())
    up = c <= lo + (float(along.max()) - lo) / 3.0
    area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)[up]
    if not len(area) or area.sum() <= 0:
        return z0, {}
    zz = np.array([ground[int(p)] for p in P[on][up]])
    total = float(area.sum())
    share = {vm.patch_names[i]: float(area[P[on][up] == i].sum()) / total for i in ground}
    return float(np.exp(np.sum(area * np.log(zz)) / total)), {n: f for n, f in share.items() if f > 0}


def canopy_zones(vm, canopies: dict) -> dict:
    """{zone name canopy_<class>: sorted cell ids (k,) int64} of the tetrahedra whose centres lie
    over a canopy class's patch (its faces, projected on xy) between ``base`` and ``height`` (m)
    above that patch's surface there. canopies: {patch name terrain_<class>: {height, base, ...}}.
    Raises CitySeamError for a mesh without tetrahedra ([mesh] cells = "poly", snappyHexMesh) or a
    canopy whose zone holds no cell (a canopy thinner or smaller than the cells)."""
    import shapely

    tets = getattr(vm, "tets", None)
    if tets is None or getattr(vm, "polymesh_dir", None):
        raise CitySeamError("[landcover] canopy: the canopy zones are made from tetrahedral cells; "
                            "use [mesh] cells = \"tet\" with the Gmsh or Netgen volume mesher")
    pts = np.asarray(vm.points, float)
    C = pts[np.asarray(tets)].mean(axis=1)
    F, P = np.asarray(vm.bfaces), np.asarray(vm.bpatch)
    out = {}
    for name, cp in canopies.items():
        zone = "canopy_" + (name[len("terrain_"):] if name.startswith("terrain_") else name)
        if name not in vm.patch_names:
            raise CitySeamError(f"[landcover] canopy of {name}: the mesh has no patch {name}")
        T = pts[F[P == vm.patch_names.index(name)]]
        lo, hi = T.min(axis=(0, 1)), T.max(axis=(0, 1))
        cand = np.flatnonzero(np.all((C[:, :2] >= lo[:2]) & (C[:, :2] <= hi[:2]), axis=1)
                              & (C[:, 2] >= lo[2] + cp["base"]) & (C[:, 2] <= hi[2] + cp["height"]))
        tree = shapely.STRtree(shapely.polygons(T[:, :, :2]))
        pi, ti = tree.query(shapely.points(C[cand, :2]), predicate="within")
        pi, first = np.unique(pi, return_index=True)  # a centre on an edge between two faces: once
        ti = ti[first]
        # the patch's height under each centre: the plane of the face it lies over
        A, B, D = T[ti, 0], T[ti, 1], T[ti, 2]
        n = np.cross(B - A, D - A)
        q = C[cand[pi]]
        zg = A[:, 2] - ((q[:, 0] - A[:, 0]) * n[:, 0] + (q[:, 1] - A[:, 1]) * n[:, 1]) / n[:, 2]
        above = q[:, 2] - zg
        cells = np.sort(cand[pi][(above >= cp["base"]) & (above <= cp["height"])])
        if not len(cells):
            raise CitySeamError(f"[landcover] canopy of {name} (base {cp['base']:g} m, height {cp['height']:g} m): "
                                "no cell centre lies in it; make the mesh finer there or the canopy larger")
        out[zone] = cells.astype(np.int64)
    return out


def _write_canopies(case: str, zones: dict, canopies: dict) -> None:
    """constant/polyMesh/cellZones (one cellZone per canopy) and constant/fvOptions (a
    DarcyForchheimer explicitPorositySource on each: d = 0, f = 2 Cd LAD; see the module doc)."""
    body = [f"{len(zones)}\n(\n"]
    for zone, cells in zones.items():
        ids = "\n".join(" ".join(map(str, cells[i:i + 16].tolist())) for i in range(0, len(cells), 16))
        body.append(f"{zone}\n{{\n    type cellZone;\ncellLabels      List<label> {len(cells)}\n(\n{ids}\n);\n}}\n")
    body.append(")\n")
    with atomic_open(os.path.join(case, "constant", "polyMesh", "cellZones"), "w") as fh:
        fh.write(_header("regIOobject", "cellZones", "constant/polyMesh"))
        fh.write("".join(body))
    opts = []
    by_zone = {"canopy_" + (n[len("terrain_"):] if n.startswith("terrain_") else n): cp for n, cp in canopies.items()}
    for zone in zones:
        cp = by_zone[zone]
        f = 2.0 * float(cp["drag"]) * float(cp["leaf_area_density"])
        opts.append(f"""{zone}_drag
{{
    // canopy drag Cd LAD |U| U: Cd = {cp['drag']:g}, LAD = {cp['leaf_area_density']:g} m^2/m^3, f = 2 Cd LAD
    type            explicitPorositySource;
    active          true;
    explicitPorositySourceCoeffs
    {{
        type            DarcyForchheimer;
        selectionMode   cellZone;
        cellZone        {zone};
        DarcyForchheimerCoeffs
        {{
            d   d [0 -2 0 0 0 0 0] (0 0 0);
            f   f [0 -1 0 0 0 0 0] ({f:.6g} {f:.6g} {f:.6g});
            coordinateSystem
            {{
                type    cartesian;
                origin  (0 0 0);
                rotation
                {{
                    type    axes;
                    e1      (1 0 0);
                    e2      (0 1 0);
                }}
            }}
        }}
    }}
}}
""")
    _write_dict(case, "constant", "fvOptions", "\n".join(opts))


def _write_dict(case: str, folder: str, name: str, body: str) -> None:
    with atomic_open(os.path.join(case, folder, name), "w") as fh:
        fh.write(_header("dictionary", name, folder) + body)


def _control_dict(iters: int, source: np.ndarray) -> str:
    x, y, z = (f"{v:.6g}" for v in source)
    return f"""libs            ("libatmosphericModels.so");

application     simpleFoam;
startFrom       latestTime;
startTime       0;
stopAt          endTime;
endTime         {iters};
deltaT          1;
writeControl    timeStep;
writeInterval   {iters};
purgeWrite      0;
writeFormat     ascii;
writePrecision  8;
timeFormat      general;
runTimeModifiable true;

functions
{{
    tracer
    {{
        // passive tracer s released at the source point (1 unit/s), turbulent Schmidt number 1
        type            scalarTransport;
        libs            ("libsolverFunctionObjects.so");
        field           s;
        alphaD          1;
        alphaDt         1;
        resetOnStartUp  false;
        writeControl    writeTime;
        fvOptions
        {{
            release
            {{
                type            scalarSemiImplicitSource;
                timeStart       0;
                duration        1e9;
                selectionMode   points;
                points          (({x} {y} {z}));
                volumeMode      absolute;
                injectionRateSuSp
                {{
                    s           (1 0);
                }}
            }}
        }}
    }}
}}
"""


FV_SCHEMES = """ddtSchemes      { default steadyState; }

gradSchemes
{
    default         Gauss linear;
    grad(U)         cellLimited Gauss linear 1;
}

divSchemes
{
    default         none;
    div(phi,U)      bounded Gauss linearUpwind grad(U);
    div(phi,k)      bounded Gauss upwind;
    div(phi,epsilon) bounded Gauss upwind;
    div(phi,s)      bounded Gauss upwind;
    div((nuEff*dev2(T(grad(U))))) Gauss linear;
}

laplacianSchemes { default Gauss linear limited corrected 0.5; }
interpolationSchemes { default linear; }
snGradSchemes   { default limited corrected 0.5; }
wallDist        { method meshWave; }
"""

FV_SOLUTION = """solvers
{
    p
    {
        solver          GAMG;
        smoother        GaussSeidel;
        tolerance       1e-7;
        relTol          0.1;
    }
    "(U|k|epsilon|s)"
    {
        solver          smoothSolver;
        smoother        symGaussSeidel;
        tolerance       1e-7;
        relTol          0.1;
    }
}

SIMPLE
{
    nNonOrthogonalCorrectors 1;
    consistent      no;
    residualControl
    {
        p               1e-4;
        U               1e-5;
        "(k|epsilon)"   1e-5;
    }
}

relaxationFactors
{
    fields          { p 0.3; }
    equations       { U 0.7; k 0.7; epsilon 0.7; s 0.9; }
}
"""

ALLRUN = """#!/bin/bash
# Run the CitySeam case: mesh check, then steady RANS (simpleFoam) with the passive tracer.
cd "${0%/*}" || exit 1
if ! command -v simpleFoam >/dev/null 2>&1 || [ -z "$WM_PROJECT_DIR" ]; then
    for rc in /usr/share/openfoam/etc/bashrc /usr/lib/openfoam/openfoam/etc/bashrc /opt/openfoam/etc/bashrc; do
        [ -f "$rc" ] && { source "$rc" >/dev/null 2>&1; break; }
    done
fi
checkMesh > log.checkMesh 2>&1 || { echo "checkMesh failed: see log.checkMesh"; exit 1; }
simpleFoam > log.simpleFoam 2>&1 || { echo "simpleFoam failed: see log.simpleFoam"; exit 1; }
echo "done: open case.foam in ParaView"
"""

ALLRUN_PARALLEL = """#!/bin/bash
# Run the CitySeam case on NPROC MPI ranks: mesh check, decomposePar (scotch), simpleFoam -parallel,
# reconstructPar of the last time. On a cluster set MPIRUN (e.g. "srun" or "mpirun --hostfile hosts").
cd "${0%/*}" || exit 1
if ! command -v simpleFoam >/dev/null 2>&1 || [ -z "$WM_PROJECT_DIR" ]; then
    for rc in /usr/share/openfoam/etc/bashrc /usr/lib/openfoam/openfoam/etc/bashrc /opt/openfoam/etc/bashrc; do
        [ -f "$rc" ] && { source "$rc" >/dev/null 2>&1; break; }
    done
fi
# Open MPI refuses to start as root unless told to (containers, CI)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
checkMesh > log.checkMesh 2>&1 || { echo "checkMesh failed: see log.checkMesh"; exit 1; }
rm -rf processor*
if ! decomposePar -force > log.decomposePar 2>&1; then
    grep -q "without the scotchDecomp library" log.decomposePar || { echo "decomposePar failed: see log.decomposePar"; exit 1; }
    echo "scotch is not in this OpenFOAM build: decomposing with the hierarchical method"
    foamDictionary -entry method -set hierarchical system/decomposeParDict > /dev/null
    decomposePar -force > log.decomposePar 2>&1 || { echo "decomposePar failed: see log.decomposePar"; exit 1; }
fi
${MPIRUN:-mpirun -np NPROC} simpleFoam -parallel > log.simpleFoam 2>&1 || { echo "simpleFoam failed: see log.simpleFoam"; exit 1; }
reconstructPar -latestTime > log.reconstructPar 2>&1 || { echo "reconstructPar failed: see log.reconstructPar"; exit 1; }
rm -rf processor*
echo "done: open case.foam in ParaView"
"""


def allrun(processors: int = 1) -> str:
    """The Allrun script: serial for 1 processor, else decomposePar / mpirun -np N / reconstructPar."""
    return ALLRUN if processors <= 1 else ALLRUN_PARALLEL.replace("NPROC", str(int(processors)))
