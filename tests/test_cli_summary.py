"""The run summary's mesh line for every kind of mesh."""
from cityseam.cli import _mesh_cells


def test_a_tetrahedral_mesh_is_counted_in_tetrahedra():
    assert _mesh_cells({"engine": "gmsh", "tetrahedra": 389758}) == "389758 tetrahedra"


def test_a_snappy_mesh_is_counted_in_cells_by_kind_most_first():
    m = {"engine": "snappy", "cells": 27154, "cell_types": {"hexahedra": 24420, "prisms": 208, "wedges": 0,
                                                            "tetrahedra": 0, "polyhedra": 2493}}
    assert _mesh_cells(m) == "27154 cells (24420 hexahedra, 2493 polyhedra, 208 prisms)"
