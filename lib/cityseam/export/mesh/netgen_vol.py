"""Netgen's native .vol mesh (written by Netgen itself in a child process) with the bc names."""
from __future__ import annotations

import os

import numpy as np

from cityseam.core.child import run_in_child
from cityseam.core.model import CitySeamError


def write_vol(vm, outdir: str, frame, name: str) -> list[str]:
    from cityseam.core.io_util import atomic_path

    path = os.path.join(outdir, f"{name}.vol")
    with atomic_path(path) as tmp:
        try:
            run_in_child("cityseam.volume.netgen_job:save_vol_job",
                         {"points": np.asarray(vm.points, float), "tets": np.asarray(vm.tets, np.int64),
                          "bfaces": np.asarray(vm.bfaces, np.int64), "bpatch": np.asarray(vm.bpatch, np.int64)},
                         {"patch_names": list(vm.patch_names), "path": tmp + ".vol"})
        except CitySeamError as exc:
            raise CitySeamError(f"{path}: Netgen could not write the .vol file: {exc}") from None
        os.replace(tmp + ".vol", tmp)
    return [path]
