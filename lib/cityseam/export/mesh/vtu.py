"""VTK unstructured grid (.vtu, through meshio): tets with their min dihedral angle, boundary
triangles with their patch id; field data maps patch names to ids."""
from __future__ import annotations

import os

import numpy as np

from cityseam.core.io_util import atomic_path

from . import patch_words


def write_vtu(vm, outdir: str, frame, name: str) -> list[str]:
    import meshio

    from cityseam.volume.mesh import tet_dihedrals

    path = os.path.join(outdir, f"{name}.vtu")
    words = patch_words(vm.patch_names)
    mind = tet_dihedrals(vm.points, vm.tets).min(axis=1)
    mesh = meshio.Mesh(
        points=np.asarray(vm.points, float),
        cells=[("tetra", np.asarray(vm.tets, np.int64)), ("triangle", np.asarray(vm.bfaces, np.int64))],
        cell_data={"patch": [np.full(len(vm.tets), -1, np.int64), np.asarray(vm.bpatch, np.int64)],
                   "min_dihedral_deg": [mind, np.zeros(len(vm.bfaces))]},
        field_data={w: np.array([i, 2]) for i, w in enumerate(words)},
    )
    with atomic_path(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu")
    return [path]
