"""``cityseam validate aij --case A``: build, mesh, solve, sample and score an AIJ case; the Markdown table.

For every (configuration, instrument, wind direction) of the case's points, in ``OUT/<config>_WD<wd>/``:
footprints.geojson (the boxes at full scale, :mod:`.site`), ``site/`` (the output of the normal
pipeline, :func:`cityseam.pipeline.run`, with the OpenFOAM case in ``site/openfoam``), the inlet k and
epsilon replaced by the measured profile, then simpleFoam (k-epsilon, as the case writer writes it) run
by the wind study's runner (:mod:`cityseam.study.solve`), and the solution sampled at the points.

Outputs in OUT: ``validation.json`` (the inlet fit, the mesh, the solver's residuals, per run and
quantity n, q, FAC2, R, NMSE, FB and W, and the count of excluded points by reason), ``points.csv``
(every measured point: its measured and predicted values, or why it was not sampled), and per run
``scatter_<run>.png`` and ``map_<run>.png``. Quantities of the split-fibre probe: the components U, V,
W (m/s), the speed |U| (m/s), the velocity ratio |U| / U_H (the measured U_H of the approach flow, and
for the prediction the inlet's speed at H) and k (m^2/s^2); of a thermistor Vs against the predicted
|U| (the lower end of the bracket |U| <= Vs <= sqrt(|U|^2 + 2k) of the data's README).
"""
from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np

from cityseam.core.io_util import atomic_open
from cityseam.core.model import CitySeamError

from . import scores as S
from . import site as site_mod
from .reader import AijCase, PointSet, read_case
from .sample import exclusions, mesh_bounds, sample_case

VALIDATION_JSON = "validation.json"
POINTS_CSV = "points.csv"
TABLE_BEGIN, TABLE_END = "<!-- cityseam-validate-aij:begin -->", "<!-- cityseam-validate-aij:end -->"
VELOCITY = ("U", "V", "W", "speed", "velocity_ratio", "Vs")


def default_data_dir() -> str:
    """samples/aij of the source tree (the case folders shipped with CitySeam)."""
    return str(Path(__file__).resolve().parents[3] / "samples" / "aij")


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_name(ps: PointSet) -> str:
    return f"{ps.config}_WD{ps.wind_direction_deg:g}".replace(".", "p")


def measured_quantities(ps: PointSet, u_h: float) -> dict:
    """{quantity: measured (n,)} of the point set (quantities with at least one value)."""
    v = ps.values
    out = {}
    if ps.instrument == "thermistor":
        out["Vs"] = v["Vs"]
    else:
        for q in ("U", "V", "W"):
            out[q] = v[q]
        speed = np.sqrt(v["U"] ** 2 + v["V"] ** 2 + v["W"] ** 2)
        out["speed"] = speed
        out["velocity_ratio"] = speed / u_h
        out["k"] = v["k"]
    return {q: a for q, a in out.items() if np.any(np.isfinite(a))}


def predicted_quantities(U: np.ndarray, k: np.ndarray, u_h_inlet: float, names) -> dict:
    """{quantity: predicted (n,)} from the sampled U (n,3) and k (n,)."""
    speed = np.linalg.norm(U, axis=1) if len(U) else np.zeros(0)
    allq = {"U": U[:, 0], "V": U[:, 1], "W": U[:, 2], "speed": speed, "velocity_ratio": speed / u_h_inlet,
            "k": k, "Vs": speed}
    return {q: allq[q] for q in names}


def w_allowance(quantity: str, u_h: float) -> float:
    """W of ``quantity`` in its unit (scores.W_FACTORS times U_H, U_H^2 or 1)."""
    f = S.W_FACTORS[quantity]
    return f if quantity == "velocity_ratio" else f * u_h ** 2 if quantity == "k" else f * u_h


def solve(case_dir: str, wind_from: float) -> dict:
    """Run the case's Allrun with the wind study's runner; the solver's state (iterations, residuals, wall_s).

    Raises CitySeamError with the log's tail when it fails; on Ctrl-C the solver's process group is stopped.
    """
    from cityseam.study.solve import _Case

    c = _Case(case_dir, wind_from)
    c.start()
    shown = -1
    try:
        while c.proc.poll() is None:
            time.sleep(2.0)
            from cityseam.study.solve import _read, parse_log

            state = parse_log(_read(os.path.join(case_dir, "log.simpleFoam")))
            step = max(1, c.total // 10)
            if state["iterations"] // step > shown:
                shown = state["iterations"] // step
                res = " ".join(f"{f} {state['final'][f]:.2e}" for f in ("Ux", "p", "k") if f in state["final"])
                _log(f"[solve] iteration {state['iterations']}/{c.total} {res}")
    except BaseException:
        c.stop()
        c.result("cancelled")
        raise
    rep = c.result()
    if rep["status"] != "ok":
        raise CitySeamError(f"{case_dir}: simpleFoam failed ({rep.get('log')}):\n{rep.get('log_tail', '')}")
    return {k: rep[k] for k in ("iterations", "end_time", "converged", "first_residuals", "final_residuals",
                                "wall_s")}


def _build(case: AijCase, ps: PointSet, run_dir: str, fit: dict, cells_per_side: int, engine: str,
           iterations: int) -> dict:
    """Footprints, the pipeline run and the inlet turbulence of one run; returns the run's "site" report."""
    from cityseam import config as config_mod
    from cityseam import pipeline

    os.makedirs(run_dir, exist_ok=True)
    fp = os.path.join(run_dir, "footprints.geojson")
    site_mod.write_footprints(case, ps.config, fp)
    wind_from = site_mod.wind_from_deg(ps.flow_dir)
    raw = site_mod.site_config(case, ps.config, fp, fit, wind_from, cells_per_side=cells_per_side, engine=engine,
                               iterations=iterations)
    cfg = config_mod.from_dict(raw, source=f"AIJ case {case.case_id} ({ps.key})", base_dir=run_dir)
    _log(f"[site] case {case.case_id} {ps.key}: wind_from {wind_from:g} deg, building_size "
         f"{raw['mesh']['building_size']:.3g} m, engine {engine}")
    t0 = time.perf_counter()
    result = pipeline.run(cfg, os.path.join(run_dir, "site"), progress=lambda m, f: None)
    mesh = result.report.get("mesh", {})
    _log(f"[site] {mesh.get('tetrahedra')} tetrahedra in {time.perf_counter() - t0:.1f} s")
    inlet = site_mod.set_inlet_turbulence(os.path.join(run_dir, "site", "openfoam"), case, fit)
    return {"wind_from": wind_from, "origin": result.report["frame"]["origin"], "config": raw,
            "tetrahedra": mesh.get("tetrahedra"), "mesh_points": mesh.get("points"),
            "building_size_m": raw["mesh"]["building_size"], "cells_per_side": cells_per_side, "engine": engine,
            "inlet_k": inlet, "site_s": round(time.perf_counter() - t0, 2)}


def _to_local(xyz_case: np.ndarray, origin) -> np.ndarray:
    off = np.array([site_mod.FALSE_ORIGIN[0] - origin[0], site_mod.FALSE_ORIGIN[1] - origin[1], 0.0])
    return np.asarray(xyz_case, float) * site_mod.SCALE + off


def validate_aij(case_id: str = "A", out: str = "validation_aij", data_dir: Optional[str] = None,
                 engine: str = "gmsh", cells_per_side: int = site_mod.CELLS_PER_SIDE,
                 iterations: int = site_mod.ITERATIONS, rescore: bool = False) -> dict:
    """Validate CitySeam on AIJ case ``case_id`` (see the module doc); returns validation.json's content.

    rescore: sample and score the solutions already in ``out`` (no meshing, no solving).
    """
    data_dir = os.path.abspath(data_dir or default_data_dir())
    out = os.path.abspath(out)
    case = read_case(data_dir, case_id)
    os.makedirs(out, exist_ok=True)
    old = {}
    if rescore:
        try:
            with open(os.path.join(out, VALIDATION_JSON)) as fh:
                old = {r["run"]: r for r in json.load(fh)["runs"]}
        except (OSError, ValueError, KeyError):
            raise CitySeamError(f"{out}: --rescore needs the {VALIDATION_JSON} of an earlier run there") from None
    runs, rows, pngs = [], [], []
    for ps in case.point_sets:
        name = run_name(ps)
        run_dir = os.path.join(out, name)
        H, u_h = case.height(ps.config), case.u_h(ps.config)
        fit = site_mod.fit_log_law(case.approach.z, case.approach.U, H, u_h,
                                   (site_mod.FIT_WINDOW[0] * H, site_mod.FIT_WINDOW[1] * H))
        if rescore:
            if name not in old:
                raise CitySeamError(f"{out}/{VALIDATION_JSON}: no run {name} to rescore")
            built, solved = old[name]["site"], old[name]["solve"]
        else:
            built = _build(case, ps, run_dir, fit, cells_per_side, engine, iterations)
            solved = solve(os.path.join(run_dir, "site", "openfoam"), built["wind_from"])
            _log(f"[solve] {solved['iterations']} iterations in {solved['wall_s']:.1f} s"
                 f"{' (converged)' if solved['converged'] else ''}")
        case_dir = os.path.join(run_dir, "site", "openfoam")
        lo, hi = mesh_bounds(case_dir)
        off = _to_local(np.zeros((1, 3)), built["origin"])[0]
        bounds_case = ((lo - off) / site_mod.SCALE, (hi - off) / site_mod.SCALE)
        reasons = exclusions(ps.xyz, case.boxes[ps.config], bounds_case)
        ok = np.array([r == "" for r in reasons])
        smp = sample_case(case_dir, _to_local(ps.xyz[ok], built["origin"]))
        U = np.full((len(ps.xyz), 3), np.nan)
        k = np.full(len(ps.xyz), np.nan)
        U[ok], k[ok] = smp["U"], smp["k"]
        meas = measured_quantities(ps, u_h)
        pred = predicted_quantities(U, k, fit["u_ref"], meas)
        sc, series = {}, {}
        for q in meas:
            w = w_allowance(q, u_h)
            sc[q] = S.score(pred[q], meas[q], w)
            series[q] = (meas[q], pred[q], w, sc[q])
        excluded: dict = {}
        for r in reasons:
            if r:
                excluded[r] = excluded.get(r, 0) + 1
        title = f"AIJ case {case.case_id}, {ps.key}: CitySeam ({built['engine']}, {built['tetrahedra']} tets, " \
                f"{solved['iterations']} iterations) against the wind tunnel"
        scatter = os.path.join(out, f"scatter_{name}.png")
        from .plots import error_map_png, scatter_png

        scatter_png(scatter, series, title)
        err_q = "speed" if "speed" in meas else next(iter(meas))
        err = (pred[err_q] - meas[err_q]) / (1.0 if err_q == "velocity_ratio" else u_h)
        emap = os.path.join(out, f"map_{name}.png")
        error_map_png(emap, ps.xyz, err, case.boxes[ps.config], title,
                      f"({err_q} predicted - measured) / U_H" if err_q != "velocity_ratio"
                      else "velocity ratio: predicted - measured")
        pngs += [scatter, emap]
        runs.append({"run": name, "config": ps.config, "instrument": ps.instrument,
                     "wind_direction_deg": ps.wind_direction_deg, "flow_dir": list(ps.flow_dir),
                     "H_m": H, "U_H": u_h, "inlet_fit": fit, "site": built, "solve": solved,
                     "sampling": {"time": smp["time"], "cells": smp["cells"], "neighbours": 8,
                                  "nearest_centre_m_max": float(smp["nearest"].max()) if len(smp["nearest"]) else None},
                     "points": {"total": len(ps.xyz), "sampled": int(ok.sum()), "excluded": excluded},
                     "scores": sc})
        for i in range(len(ps.xyz)):
            row = {"case_id": case.case_id, "config": ps.config, "instrument": ps.instrument,
                   "wind_direction_deg": f"{ps.wind_direction_deg:g}", "point_id": int(ps.point_id[i]),
                   "x": f"{ps.xyz[i, 0]:.6g}", "y": f"{ps.xyz[i, 1]:.6g}", "z": f"{ps.xyz[i, 2]:.6g}",
                   "status": "sampled" if ok[i] else "excluded", "reason": reasons[i]}
            for q in ("U", "V", "W", "speed", "velocity_ratio", "k", "Vs"):
                m = meas.get(q)
                row[f"measured_{q}"] = "" if m is None or not np.isfinite(m[i]) else f"{m[i]:.6g}"
                p = pred.get(q)
                row[f"predicted_{q}"] = "" if p is None or not np.isfinite(p[i]) else f"{p[i]:.6g}"
            rows.append(row)
    validation = {"case": case.case_id, "data": data_dir, "sources": [os.path.relpath(p, data_dir)
                                                                     for p in case.sources],
                  "scale": site_mod.SCALE, "model": "steady RANS, standard k-epsilon (simpleFoam), wall functions",
                  "acceptance": {"q_velocity": S.ACCEPT_Q}, "D": S.D_RELATIVE, "W_factors": S.W_FACTORS,
                  "runs": runs, "outputs": [VALIDATION_JSON, POINTS_CSV] + [os.path.basename(p) for p in pngs]}
    with atomic_open(os.path.join(out, POINTS_CSV), "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    with atomic_open(os.path.join(out, VALIDATION_JSON), "w") as fh:
        json.dump(_finite(validation), fh, indent=1)
    return validation


def _finite(obj):
    """NaN and inf as null (JSON has neither)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _f(v, fmt: str = ".2f") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def table_markdown(validation: dict) -> str:
    """The Markdown table of a validation.json: per run and quantity the scores beside the acceptance level."""
    lines = ["| case | config | WD | quantity | n | q | FAC2 | R | NMSE | FB | q >= 0.66 |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for r in validation["runs"]:
        for q, s in r["scores"].items():
            ok = "" if q not in VELOCITY else ("yes" if (s["q"] or 0) >= S.ACCEPT_Q else "**no**")
            lines.append(f"| {validation['case']} | {r['config']} | {r['wind_direction_deg']:g} | {q} | {s['n']} | "
                         f"{_f(s['q'])} | {_f(s['FAC2'])} | {_f(s['R'])} | {_f(s['NMSE'], '.3f')} | "
                         f"{_f(s['FB'], '+.3f')} | {ok} |")
        st, sv = r["site"], r["solve"]
        ex = ", ".join(f"{n} {why}" for why, n in r["points"]["excluded"].items()) or "none excluded"
        notes.append(f"Case {validation['case']} {r['run']}: {st['engine']} mesh, {st['tetrahedra']} tetrahedra, "
                     f"building cells {st['building_size_m']:.3g} m at 1:{validation['scale']:g} "
                     f"({st['cells_per_side']} per side of the {st['building_size_m'] * st['cells_per_side']:.3g} m "
                     f"building), {sv['iterations']} iterations{' (converged)' if sv['converged'] else ''}, "
                     f"{sv['wall_s']:.0f} s; points {r['points']['sampled']}/{r['points']['total']} sampled "
                     f"({ex}). Inlet: log law through U_H = {r['inlet_fit']['u_ref']:.3f} m/s at H, z0 = "
                     f"{r['inlet_fit']['z0']:.2e} m model scale (rms {r['inlet_fit']['rms']:.2f} m/s over "
                     f"z = {r['inlet_fit']['window'][0]:g}-{r['inlet_fit']['window'][1]:g} m); k measured.")
    return "\n".join(lines) + "\n\n" + "\n\n".join(notes) + "\n"


def update_marked(path: str, table: str) -> None:
    """Replace the text between :data:`TABLE_BEGIN` and :data:`TABLE_END` in ``path`` by ``table``."""
    try:
        text = open(path, encoding="utf-8").read()
    except OSError as exc:
        raise CitySeamError(f"--into {path}: cannot read it: {exc.strerror or exc}") from None
    a, b = text.find(TABLE_BEGIN), text.find(TABLE_END)
    if a < 0 or b < a:
        raise CitySeamError(f"--into {path}: no {TABLE_BEGIN} ... {TABLE_END} block to put the table in")
    new = text[:a + len(TABLE_BEGIN)] + "\n" + table + text[b:]
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write(new)


def run_validate_command(args) -> int:
    """``cityseam validate aij ...`` for the parsed arguments; returns the exit code."""
    out = os.path.abspath(args.out or f"validation_aij_{args.case}")
    vpath = os.path.join(out, VALIDATION_JSON)
    if args.table and os.path.exists(vpath) and not args.rescore:
        with open(vpath) as fh:
            validation = json.load(fh)
    else:
        validation = validate_aij(args.case, out, args.data, engine=args.engine, cells_per_side=args.cells_per_side,
                                  iterations=args.iterations, rescore=args.rescore)
    table = table_markdown(validation)
    print(table)
    for path in args.into or []:
        update_marked(path, table)
        print(f"table written into {path}")
    print("outputs: " + ", ".join(os.path.join(out, p) for p in validation["outputs"]))
    return 0
