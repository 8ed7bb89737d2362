"""The child-process runner: arrays round-trip, progress arrives, crashes become clear errors."""
import os

import numpy as np
import pytest

from cityseam.core.child import run_in_child
from cityseam.core.model import CitySeamError


@pytest.fixture(autouse=True)
def tests_on_child_path(monkeypatch):
    """The child imports the job module from tests/."""
    monkeypatch.setenv("PYTHONPATH", os.path.dirname(os.path.abspath(__file__)))


def test_arrays_round_trip_and_progress():
    seen = []
    out, info = run_in_child("childjobs:double", {"x": np.arange(5.0)}, {"factor": 3},
                             progress=lambda m, f: seen.append((m, f)))
    assert np.array_equal(out["y"], np.arange(5.0) * 3)
    assert info["n"] == 5
    assert ("doubling", 0.5) in seen


def test_crash_in_child_is_reported_with_its_output():
    with pytest.raises(CitySeamError, match="exit code .*\n.*about to crash"):
        run_in_child("childjobs:crash", {}, {})
