"""cityseam validate aij: the scores on hand cases, the case reader, the site's inlet and a coarse Case A end to end."""
import csv
import json
import math
import os
import re

import numpy as np
import pytest

from cityseam.core.model import CitySeamError
from cityseam.export.openfoam_case import foam_bashrc
from cityseam.validate import scores as S
from cityseam.validate.reader import Box, read_case
from cityseam.validate.run import default_data_dir, table_markdown, validate_aij
from cityseam.validate.sample import INSIDE, OUTSIDE, exclusions
from cityseam.validate.site import fit_log_law, wind_from_deg

M = np.array([1.0, 2.0, 3.0, 4.0])


def test_a_perfect_prediction_scores_q_1_fac2_1_nmse_0_fb_0():
    s = S.score(M, M, w=0.1)
    assert s["n"] == 4
    assert s["q"] == 1.0 and s["FAC2"] == 1.0
    assert s["NMSE"] == 0.0 and s["FB"] == 0.0
    assert s["R"] == pytest.approx(1.0)


def test_a_20_percent_overprediction_gives_the_fb_and_nmse_computed_on_paper():
    P = 1.2 * M
    # FB = (mean M - mean P) / (0.5 (mean M + mean P)) = (2.5 - 3.0) / 2.75
    assert S.fractional_bias(P, M) == pytest.approx(-0.5 / 2.75)
    # NMSE = mean(0.04 M^2) / (mean P mean M) = 0.04 * 7.5 / (3.0 * 2.5) = 0.04
    assert S.nmse(P, M) == pytest.approx(0.04)
    assert S.hit_rate(P, M, w=0.0) == 1.0  # 20 % is inside the 25 % band
    assert S.fac2(P, M) == 1.0
    # 30 % is outside the band unless W allows it: only M = 1 (error 0.3) hits with W = 0.35
    assert S.hit_rate(1.3 * M, M, w=0.0) == 0.0
    assert S.hit_rate(1.3 * M, M, w=0.35) == 0.25


def test_underprediction_gives_a_positive_fb_and_fac2_counts_factor_two():
    assert S.fractional_bias(0.5 * M, M) > 0
    assert S.fac2(np.array([0.5, 2.0, 2.01, 0.49, -1.0]), np.ones(5)) == pytest.approx(0.4)


def test_nan_pairs_are_left_out_of_every_score():
    P = np.array([1.0, np.nan, 3.0, 10.0])
    Mm = np.array([1.0, 2.0, 3.0, np.nan])
    s = S.score(P, Mm, w=0.0)
    assert s["n"] == 2 and s["q"] == 1.0 and s["NMSE"] == 0.0
    assert math.isnan(S.hit_rate([np.nan], [1.0], 0.1))


def test_points_inside_a_building_are_masked_with_a_reason():
    box = Box(np.array([-0.04, -0.04, 0.0]), np.array([0.04, 0.04, 0.16]))
    pts = np.array([[0.0, 0.0, 0.08],      # inside
                    [0.04, 0.0, 0.10],     # on the leeward face: not a fluid point either
                    [0.06, 0.0, 0.10],     # in the wake
                    [5.0, 0.0, 0.10]])     # beyond the mesh
    bounds = (np.array([-1.0, -1.0, 0.0]), np.array([2.0, 1.0, 1.0]))
    assert exclusions(pts, [box], bounds) == [INSIDE, INSIDE, "", OUTSIDE]


def test_the_shipped_case_a_reads_as_186_points_around_one_box():
    case = read_case(default_data_dir(), "A")
    assert list(case.boxes) == ["default"] and len(case.boxes["default"]) == 1
    assert case.height("default") == pytest.approx(0.16)
    assert case.u_h("default") == pytest.approx(4.491)  # measured at z = H
    (ps,) = case.point_sets
    assert len(ps.point_id) == 186 and ps.flow_dir == (1.0, 0.0)
    assert np.all(ps.xyz[:, 1] <= 0)  # the y <= 0 half
    assert np.isfinite(ps.values["U"]).all() and np.isnan(ps.values["Vs"]).all()
    assert len(case.approach.z) == 24


def test_a_nonzero_direction_without_a_directions_table_is_refused(tmp_path):
    src = default_data_dir()
    (tmp_path / "cases" / "A").mkdir(parents=True)
    (tmp_path / "approach_flow.csv").write_text(open(os.path.join(src, "approach_flow.csv")).read())
    (tmp_path / "cases" / "A" / "geometry.json").write_text(open(os.path.join(src, "cases/A/geometry.json")).read())
    rows = open(os.path.join(src, "cases/A/points.csv")).read().splitlines()
    rows[1] = rows[1].replace("split_fibre,1,0,", "split_fibre,1,45,")
    (tmp_path / "cases" / "A" / "points.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(CitySeamError, match="directions.csv"):
        read_case(str(tmp_path), "A")


def test_the_aij_flow_along_x_is_the_wind_from_the_west():
    assert wind_from_deg((1.0, 0.0)) == 270.0  # toward +x = east: from the west
    assert wind_from_deg((0.0, 1.0)) == 180.0  # toward north: from the south
    assert wind_from_deg((math.cos(math.radians(45)), -math.sin(math.radians(45)))) == pytest.approx(315.0)


def test_the_log_law_fit_recovers_the_roughness_of_a_log_law_profile():
    z = np.geomspace(0.005, 0.6, 20)
    z0, H = 3e-4, 0.16
    U = 4.0 * np.log((z + z0) / z0) / math.log((H + z0) / z0)
    fit = fit_log_law(z, U, H, 4.0, (0.01, 0.28))
    assert fit["z0"] == pytest.approx(z0, rel=1e-3)
    assert fit["rms"] < 1e-3 and fit["points"] == int(np.sum((z >= 0.01) & (z <= 0.28)))


needs_foam = pytest.mark.skipif(foam_bashrc() is None, reason="OpenFOAM (Debian package openfoam) not installed")


@pytest.mark.slow
@needs_foam
def test_a_coarse_case_a_run_accounts_for_every_measured_point(tmp_path):
    pytest.importorskip("gmsh")
    out = tmp_path / "aij"
    v = validate_aij("A", str(out), cells_per_side=6, iterations=20)
    saved = json.load(open(out / "validation.json"))
    assert saved["case"] == "A" and len(saved["runs"]) == 1
    run = saved["runs"][0]
    assert run["points"]["total"] == 186
    assert run["points"]["sampled"] + sum(run["points"]["excluded"].values()) == 186
    assert run["solve"]["iterations"] == 20
    for q in ("U", "V", "W", "speed", "velocity_ratio", "k"):
        s = run["scores"][q]
        assert s["n"] == run["points"]["sampled"] and 0.0 <= s["q"] <= 1.0
    # even 20 iterations put the speed on the measurements' side: a sign or frame error would not
    assert run["scores"]["speed"]["R"] > 0.5 and run["scores"]["V"]["R"] > 0.5
    rows = list(csv.DictReader(open(out / "points.csv")))
    assert sorted(int(r["point_id"]) for r in rows) == list(range(1, 187))
    for r in rows:
        assert (r["status"] == "sampled" and r["predicted_U"] and not r["reason"]) or \
               (r["status"] == "excluded" and r["reason"] and not r["predicted_U"])
        assert r["measured_U"]
    for name in saved["outputs"]:
        assert (out / name).stat().st_size > 0
    k_inlet = open(out / "default_WD0" / "site" / "openfoam" / "0" / "k").read()
    assert re.search(r"inlet\s*\{\s*type\s+fixedValue;\s*value\s+nonuniform List<scalar>", k_inlet)
    assert "| A | default | 0 | speed | 186 |" in table_markdown(v)
