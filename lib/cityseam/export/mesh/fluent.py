"""Fluent / TGrid ASCII mesh (.msh): one cell zone "fluid", one interior zone, one named face zone per patch.

Face sections list "n0 n1 n2 c0 c1" (hexadecimal, 1-based): by the right-hand rule the face
normal points towards c0; boundary faces have c1 = 0 (their normal points into the domain).
Zone types: terrain/buildings wall, inlet velocity-inlet, outlet pressure-outlet, sides and top
symmetry (round domain: pressure-far-field).
"""
from __future__ import annotations

import os

import numpy as np

from cityseam.core.io_util import atomic_open

from . import patch_words, rows_text
from .openfoam import face_topology

# zone name -> (bc type code in the face header, zone type in section 45)
ZONE_TYPES = {
    "interior": (2, "interior"), "wall": (3, "wall"), "velocity-inlet": (10, "velocity-inlet"),
    "pressure-outlet": (5, "pressure-outlet"), "symmetry": (7, "symmetry"),
    "pressure-far-field": (9, "pressure-far-field"),
}


def zone_type(name: str, ptype: str) -> str:
    if name == "inlet":
        return "velocity-inlet"
    if name == "outlet":
        return "pressure-outlet"
    if ptype == "wall":
        return "wall"
    if ptype == "symmetry":
        return "symmetry"
    return "pressure-far-field"


def _faces_block(nodes: np.ndarray, c0: np.ndarray, c1: np.ndarray) -> str:
    return rows_text(np.column_stack([nodes + 1, c0, c1]), "%x")


def write_fluent(vm, outdir: str, frame, name: str) -> list[str]:
    path = os.path.join(outdir, f"{name}.msh")
    topo = face_topology(vm)
    words = patch_words(vm.patch_names)
    nn, nc, nf = len(vm.points), len(vm.tets), len(topo["faces"])
    ni = len(topo["neighbour"])
    with atomic_open(path, "w") as fh:
        fh.write(f'(0 "CitySeam volume mesh {name}: local frame, metres")\n(1 "CitySeam")\n(2 3)\n')
        fh.write(f"(10 (0 1 {nn:x} 0 3))\n")
        fh.write(f"(10 (1 1 {nn:x} 1 3)(\n")
        fh.write(rows_text(np.asarray(vm.points, float), "%.10e") + "))\n")
        fh.write(f"(12 (0 1 {nc:x} 0))\n(12 (2 1 {nc:x} 1 2))\n")
        fh.write(f"(13 (0 1 {nf:x} 0))\n")
        f = topo["faces"]
        own = topo["owner"] + 1
        zones = [(2, "fluid", "fluid"), (3, "interior", "interior-fluid")]
        # internal faces are oriented owner -> neighbour: the normal points to c0 = neighbour
        fh.write(f"(13 (3 1 {ni:x} 2 3)(\n")
        fh.write(_faces_block(f[:ni], topo["neighbour"] + 1, own[:ni]) + "))\n")
        zid = 4
        for i, w in enumerate(words):
            cnt = int(topo["patch_count"][i])
            if cnt == 0:
                continue
            s = int(topo["patch_start"][i])
            zt = zone_type(vm.patch_names[i], vm.patch_types.get(vm.patch_names[i], "patch"))
            code = ZONE_TYPES[zt][0]
            fh.write(f"(13 ({zid:x} {s + 1:x} {s + cnt:x} {code:x} 3)(\n")
            # boundary faces are stored out of the domain: reverse them so the normal points into c0
            fh.write(_faces_block(f[s:s + cnt][:, ::-1], own[s:s + cnt], np.zeros(cnt, np.int64)) + "))\n")
            zones.append((zid, zt, w))
            zid += 1
        for z, zt, w in zones:
            fh.write(f"(45 ({z} {zt} {w})())\n")
    return [path]
