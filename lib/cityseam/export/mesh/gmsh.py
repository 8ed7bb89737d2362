"""Gmsh 2.2 ASCII mesh with $PhysicalNames: one 2D physical group per patch, one 3D group "fluid"."""
from __future__ import annotations

import os

import numpy as np

from cityseam.core.io_util import atomic_open

from . import patch_words, rows_text


def write_gmsh(vm, outdir: str, frame, name: str) -> list[str]:
    path = os.path.join(outdir, f"{name}_gmsh22.msh")
    words = patch_words(vm.patch_names)
    npatch = len(words)
    n, nb, nt = len(vm.points), len(vm.bfaces), len(vm.tets)
    with atomic_open(path, "w") as fh:
        fh.write("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n")
        fh.write(f"{npatch + 1}\n")
        for i, w in enumerate(words):
            fh.write(f'2 {i + 1} "{w}"\n')
        fh.write(f'3 {npatch + 1} "fluid"\n$EndPhysicalNames\n$Nodes\n{n}\n')
        fh.write(rows_text(np.column_stack([np.arange(1, n + 1), vm.points]), ["%d", "%.10g", "%.10g", "%.10g"])
                 + "$EndNodes\n$Elements\n" + f"{nb + nt}\n")
        tag = np.asarray(vm.bpatch, np.int64) + 1
        tri = np.column_stack([np.arange(1, nb + 1), np.full(nb, 2), np.full(nb, 2), tag, tag, vm.bfaces + 1])
        fh.write(rows_text(tri, "%d"))
        tet = np.column_stack([np.arange(nb + 1, nb + nt + 1), np.full(nt, 4), np.full(nt, 2),
                               np.full(nt, npatch + 1), np.full(nt, npatch + 1), vm.tets + 1])
        fh.write(rows_text(tet, "%d") + "$EndElements\n")
    return [path]
