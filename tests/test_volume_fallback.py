"""When a volume mesher fails: a short message naming the engine and what it said, and with engine
"auto" the other engine tried once where it can make the same mesh."""
import pytest

from cityseam.core.model import CitySeamError
from cityseam.volume import mesh as vmesh

CHILD_ERROR = CitySeamError(
    "cityseam.volume.gmsh_job:mesh_job failed in its child process (exit code 1):\n"
    "Info    : Meshing 3D...\n"
    "Traceback (most recent call last):\n"
    '  File "/x/cityseam/core/child.py", line 120, in _main\n'
    "    result = func(arrays, params)\n"
    "Exception: HXT 3D mesh failed")


def test_a_child_failure_is_named_by_its_engine_without_the_traceback():
    msg = vmesh.child_failure("Gmsh", CHILD_ERROR)
    assert msg.startswith("Gmsh volume meshing failed (mesh_job failed in its child process (exit code 1))")
    assert "Exception: HXT 3D mesh failed" in msg and "Info    : Meshing 3D..." in msg
    assert "Traceback" not in msg and "File " not in msg and "result = func" not in msg


@pytest.mark.parametrize("asked, engine, layers, expected", [
    ("auto", "gmsh", 0, "netgen"),     # HXT failed: Netgen makes the same mesh
    ("auto", "netgen", 0, "gmsh"),
    ("auto", "netgen", 3, None),       # prism layers: only Netgen makes them
    ("gmsh", "gmsh", 0, None),         # an engine the user chose is never swapped
    ("netgen", "netgen", 0, None),
])
def test_the_other_engine_is_tried_only_for_auto_and_only_where_it_can_make_the_mesh(asked, engine, layers, expected):
    assert vmesh._fallback_engine(asked, engine, {"boundary_layers": layers}) == expected
