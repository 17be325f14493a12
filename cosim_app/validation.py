"""Validation report of the soil tiers: ``cosim validation [--out DIR] [--quick]``.

Every comparison of the soil tiers' validation, each as a table of value, reference, error, limit and verdict, computed in
the run (nothing is copied from an earlier run) and written to ``DIR/validation.md`` with PNGs:

1. closed forms: the SCM plate against Bekker's plate law; the Bekker tier against Bekker's rigid-wheel
   sinkage;
2. traction consistency between the tiers on the single-wheel rig (smooth wheel, first pass, no
   bulldozing), several soils and slips, and the SCM formulation options at 20 % slip;
3. grid convergence of SCM (10 mm against 5 mm);
4. multipass: a 5-pass SCM series, shear kept against reset, and a rigid-plastic series from Bekker's
   pressure law (no rebound, rut floor flat) as the reference for the sinkage;
5. bulldozing: the resistance SCM's pile makes on a wheel held at fixed sinkage against Bekker's
   bulldozing-resistance formula;
6. a published single-wheel experiment (cosim_app/presets/validation/) through the rig for both tiers.

``--quick`` runs a small subset (tests/test_validation.py).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import yaml
from scipy.integrate import quad
from scipy.optimize import brentq

from .config import soil_presets
from cosim.terrain import SoilParameters

SOIL_FIELDS = ("k_c_N_per_m_n1", "k_phi_N_per_m_n2", "n", "cohesion_Pa", "friction_angle_deg", "shear_modulus_K_m",
               "density_kg_per_m3", "repose_angle_deg")
DATA_DIR = Path(__file__).parent / "presets" / "validation"
SMOOTH_WHEEL = {"radius_m": 0.125, "width_m": 0.125, "mass_kg": 2.0, "grouser_count": 0, "grouser_height_m": 0.0}
LOAD_N = 245.0  # the rig case: 25 kg under Earth gravity
CONSISTENCY_SOILS = ("paper_table1", "lunar_nominal_bekker", "wong_LETE_sand")
SLIPS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.7)
LIMITS = {"sinkage": 0.05, "dp_over_w": 0.03, "torque": 0.10, "grid": 0.03, "multipass": 0.10}


# -- rig runs ---------------------------------------------------------------------------------------------
def soil_mapping(soil: SoilParameters) -> dict:
    return {k: getattr(soil, k) for k in SOIL_FIELDS if getattr(soil, k) is not None}


def rig_data(soil: dict, tiers: dict, *, load_N=LOAD_N, wheel=None, spacing_m=0.01, passes=1, pass_spacing_m=0.4,
             settle_m=0.3, average_m=0.2, gravity_m_per_s2=9.81, omega=1.0) -> dict:
    """A slip-mode rig file (as ``cosim rig`` reads it) long enough for its windows and passes."""
    start = 0.3 + (passes - 1) * pass_spacing_m
    length = start + (passes - 1) * pass_spacing_m + settle_m + average_m + 0.5
    return {"name": "validation", "gravity_m_per_s2": gravity_m_per_s2,
            "simulation": {"communication_step_s": 0.001, "record_every_steps": 50},
            "terrain": {"type": "flat", "x_range_m": [0.0, round(length, 2)], "y_range_m": [-0.2, 0.2],
                        "spacing_m": spacing_m, "soil": soil},
            "rig": {"wheel": dict(wheel or SMOOTH_WHEEL), "vertical_load_N": load_N,
                    "angular_velocity_rad_per_s": omega, "mode": "slip", "slips": [0.0], "passes": passes,
                    "pass_spacing_m": pass_spacing_m, "settle_travel_m": settle_m, "average_travel_m": average_m,
                    "start_x_m": start, "tiers": tiers}}


class RigRunner:
    """Runs rig points into numbered folders under ``out`` and keeps their rows (one per pass).

    ``window_scale`` shortens the settling and averaging travel (the quick subset)."""

    def __init__(self, out: Path, window_scale: float = 1.0):
        self.out, self.count, self.cpu_s, self.window_scale = out / "runs", 0, 0.0, window_scale

    def run(self, data: dict, tier: str, slip: float) -> list[dict]:
        from .rig import parse_rig, run_rig_point

        self.count += 1
        data = copy.deepcopy(data)
        for key in ("settle_travel_m", "average_travel_m"):
            data["rig"][key] *= self.window_scale
        rig = parse_rig(data, Path("."), "validation")
        start = time.process_time()
        rows = run_rig_point(rig, tier, slip, self.out / f"{self.count:03d}_{tier}_s{slip:.2f}")
        self.cpu_s += time.process_time() - start
        return rows


def _check(section, case, quantity, value, reference, error, limit, unit=""):
    verdict = "info" if limit is None else ("pass" if abs(error) <= limit else "FAIL")
    return {"section": section, "case": case, "quantity": quantity, "value": value, "reference": reference,
            "error": error, "limit": limit, "unit": unit, "verdict": verdict}


def _rel(value, reference):
    return (value - reference) / reference if reference else math.nan


# -- 1. closed forms -----------------------------------------------------------------------------------------
def plate_sinkage(soil: SoilParameters, load_N: float, length_m: float, width_m: float, spacing_m=0.01, h=1e-3,
                  end_s=3.0, ramp_s=1.0) -> float:
    """A plate (1 DOF) pressed into fresh SCM soil by a load ramped up over ``ramp_s``, damped by the rig."""
    from contact_slaves.scm import BODY_PLATE, ScmParameters, model_vector, soil_vector, step_body_on_terrain
    from cosim.terrain import flat_terrain

    terrain = flat_terrain((-0.4, 0.4), (-0.3, 0.3), spacing_m, soil=soil)
    mass = load_N / 9.81
    model, soil_values = model_vector(ScmParameters(), mass), soil_vector(soil)
    centre, velocity = np.array([0.5 * spacing_m, 0.5 * spacing_m, 0.0]), 0.0
    for n in range(int(round(end_s / h))):
        force, _, _ = step_body_on_terrain(terrain, "plate", BODY_PLATE, centre, np.eye(3),
                                           np.array([0.0, 0.0, velocity]), np.zeros(3), np.array([length_m, width_m]),
                                           soil_values, model, h)
        terrain.commit()
        velocity += (force[2] - load_N * min(1.0, (n + 1) * h / ramp_s) - 100.0 * mass * velocity) / mass * h
        centre[2] += velocity * h
    return -centre[2]


def closed_form_checks() -> list[dict]:
    from contact_slaves.bekker import closed_form_static_sinkage, normal_load_pressure_only

    soils, rows = soil_presets(), []
    for soil_id, load, length, width in (("paper_table1", 80.0, 0.2, 0.1), ("wong_LETE_sand", 400.0, 0.1, 0.3)):
        soil = soils[soil_id]
        b = min(length, width)
        expected = (load / (length * width * (soil.k_c_N_per_m_n1 / b + soil.k_phi_N_per_m_n2))) ** (1 / soil.n)
        value = plate_sinkage(soil, load, length, width)
        rows.append(_check("closed forms", f"SCM plate {length}x{width} m, {load:g} N, {soil_id}", "sinkage_m",
                           value, expected, _rel(value, expected), 0.03, "m"))
    for soil_id, load in (("wong_dry_sand_LLL", 245.0), ("lunar_nominal_bekker", 100.0)):
        soil = soils[soil_id]
        args = (soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n)
        value = brentq(lambda z: normal_load_pressure_only(z, 0.125, 0.125, *args) - load, 1e-8, 0.125)
        expected = closed_form_static_sinkage(load, *args, 0.125, 0.25)
        rows.append(_check("closed forms", f"Bekker wheel arc vs Bekker's closed form, {load:g} N, {soil_id}",
                           "sinkage_m", value, expected, _rel(value, expected), 0.05, "m"))
    return rows


# -- 2. consistency and 3. grid ------------------------------------------------------------------------------
def consistency(runner: RigRunner, soils, slips) -> tuple[list[dict], dict]:
    presets, rows, curves = soil_presets(), [], {}
    for soil_id in soils:
        soil = soil_mapping(presets[soil_id])
        data = rig_data(soil, {"bekker": {"type": "bekker"}, "scm": dict(SCM_FIRST_PASS)})
        curves[soil_id] = {"slip": list(slips), "bekker": [], "scm": []}
        for slip in slips:
            bekker, scm = runner.run(data, "bekker", slip)[0], runner.run(data, "scm", slip)[0]
            curves[soil_id]["bekker"].append(bekker)
            curves[soil_id]["scm"].append(scm)
            case = f"{soil_id}, s = {slip:.1f}"
            rows += [
                _check("consistency", case, "sinkage_m", scm["sinkage_m"], bekker["sinkage_m"],
                       _rel(scm["sinkage_m"], bekker["sinkage_m"]), LIMITS["sinkage"], "m"),
                _check("consistency", case, "dp_over_w", scm["dp_over_w"], bekker["dp_over_w"],
                       scm["dp_over_w"] - bekker["dp_over_w"], LIMITS["dp_over_w"], "(abs)"),
                _check("consistency", case, "torque_Nm", scm["torque_Nm"], bekker["torque_Nm"],
                       _rel(scm["torque_Nm"], bekker["torque_Nm"]), LIMITS["torque"], "N m")]
    return rows, curves


# SCM as the single-point tier's like: no soil displacement (neither bulldozing nor erosion: the Bekker tier has
# none); what erosion does is measured as one of the formulation options
SCM_FIRST_PASS = {"type": "scm", "bulldozing": False, "erosion": False}
FORMULATIONS = {"default (wheel_normal, wong_reece)": {},
                "with erosion of the rut walls": {"erosion": True},
                "terrain_normal": {"normal_direction": "terrain_normal"},
                "node_time shear": {"shear_displacement": "node_time"},
                "elastic 2e8 Pa/m": {"elastic_modulus_Pa_per_m": 2.0e8}}


def formulations(runner: RigRunner, soils, slip=0.2) -> list[dict]:
    presets, rows = soil_presets(), []
    for soil_id in soils:
        tiers = {"bekker": {"type": "bekker"}}
        tiers.update({f"scm{k}": {**SCM_FIRST_PASS, **v} for k, v in enumerate(FORMULATIONS.values())})
        data = rig_data(soil_mapping(presets[soil_id]), tiers)
        bekker = runner.run(data, "bekker", slip)[0]
        # the rebound arc: a 4x heavier slider (the same 245 N, partly carried by a counter force) lets the
        # coupling take a 4x stiffer unloading modulus, so the soil springs back 4x less behind the bottom
        heavy = copy.deepcopy(data)
        heavy["rig"]["slider_mass_kg"] = 4 * LOAD_N / 9.81
        runs = [(name, data, f"scm{k}") for k, name in enumerate(FORMULATIONS)]
        runs.append(("default, 4x stiffer elastic cap (4x slider mass)", heavy, "scm0"))
        for name, rig, tier in runs:
            scm = runner.run(rig, tier, slip)[0]
            case = f"{soil_id}, s = {slip:.1f}, {name}"
            rows += [_check("formulation", case, "sinkage_m", scm["sinkage_m"], bekker["sinkage_m"],
                            _rel(scm["sinkage_m"], bekker["sinkage_m"]), LIMITS["sinkage"], "m"),
                     _check("formulation", case, "dp_over_w", scm["dp_over_w"], bekker["dp_over_w"],
                            scm["dp_over_w"] - bekker["dp_over_w"], LIMITS["dp_over_w"], "(abs)"),
                     _check("formulation", case, "torque_Nm", scm["torque_Nm"], bekker["torque_Nm"],
                            _rel(scm["torque_Nm"], bekker["torque_Nm"]), LIMITS["torque"], "N m")]
    return rows


def grid_convergence(runner: RigRunner, soils, slip=0.2) -> list[dict]:
    presets, rows = soil_presets(), []
    for soil_id in soils:
        soil = soil_mapping(presets[soil_id])
        coarse, fine = (runner.run(rig_data(soil, {"scm": dict(SCM_FIRST_PASS)}, spacing_m=dx),
                                   "scm", slip)[0] for dx in (0.01, 0.005))
        for quantity in ("sinkage_m", "drawbar_pull_N", "torque_Nm"):
            rows.append(_check("grid", f"{soil_id}, s = {slip:.1f}, 10 mm vs 5 mm", quantity, coarse[quantity],
                               fine[quantity], _rel(coarse[quantity], fine[quantity]), LIMITS["grid"]))
    return rows


# -- 4. multipass ----------------------------------------------------------------------------------------------
def rigid_plastic_multipass(load_N, radius_m, width_m, soil: SoilParameters, passes: int) -> list[float]:
    """Sinkage below the undisturbed surface after each pass of the same rigid wheel in one rut.

    Bekker's pressure p = (k_c/b + k_phi) z^n on the leading arc (no shear, no rebound: rigid-plastic);
    a pass leaves a flat rut floor at its depth; the next pass reloads that soil rigidly to the pressure
    of its total sinkage, so it needs only the extra depth whose arc carries the load. b is the smaller
    side of the contact patch, min(width, R sin theta_1), for every pass.
    """
    k_c, k_phi, n = soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n

    def load(extra, floor):
        theta1 = math.acos(1.0 - extra / radius_m)
        b = min(width_m, radius_m * math.sin(theta1))
        k = k_c / b + k_phi
        integrand = lambda t: k * (floor + radius_m * (math.cos(t) - math.cos(theta1))) ** n * math.cos(t)  # noqa: E731
        return radius_m * width_m * quad(integrand, 0.0, theta1)[0]

    sinkages, floor = [], 0.0
    for _ in range(passes):
        extra = brentq(lambda e: load(e, floor) - load_N, 1e-9, radius_m * 0.999)
        floor += extra
        sinkages.append(floor)
    return sinkages


def multipass(runner: RigRunner, passes: int, soil_id="lunar_nominal_bekker", slip=0.2) -> tuple[list[dict], dict]:
    presets, rows, series = soil_presets(), [], {}
    soil = presets[soil_id]
    for history in ("kept", "reset"):
        data = rig_data(soil_mapping(soil), {history: {**SCM_FIRST_PASS, "shear_history": history}},
                        passes=passes)
        series[history] = runner.run(data, history, slip)
    kept = series["kept"]
    for k in range(1, passes):
        case = f"{soil_id}, s = {slip:.1f}, pass {k} vs pass {k - 1} (shear kept)"
        rows.append(_check("multipass", case, "drawbar_pull_N (>= previous pass)", kept[k]["drawbar_pull_N"],
                           kept[k - 1]["drawbar_pull_N"], float(kept[k]["drawbar_pull_N"] < kept[k - 1]["drawbar_pull_N"]),
                           0.0))
        rows.append(_check("multipass", case, "sinkage_increment_m (< previous increment)",
                           kept[k]["sinkage_increment_m"], kept[k - 1]["sinkage_increment_m"],
                           float(kept[k]["sinkage_increment_m"] >= kept[k - 1]["sinkage_increment_m"]), 0.0, "m"))
    reset = series["reset"]
    rows.append(_check("multipass", f"{soil_id}, s = {slip:.1f}, pass 1 with shear reset (the alternative)",
                       "drawbar_pull_N vs pass 0", reset[1]["drawbar_pull_N"], reset[0]["drawbar_pull_N"],
                       _rel(reset[1]["drawbar_pull_N"], reset[0]["drawbar_pull_N"]), None, "N"))
    # rigid-plastic reference: the same soil without shear strength (pressure only)
    frictionless = dataclasses.replace(soil, cohesion_Pa=0.0, friction_angle_deg=0.0, repose_angle_deg=35.0)
    data = rig_data(soil_mapping(frictionless), {"pressure_only": dict(SCM_FIRST_PASS)}, passes=passes)
    pressure_only = runner.run(data, "pressure_only", slip)
    reference = rigid_plastic_multipass(LOAD_N, 0.125, 0.125, frictionless, passes)
    series["pressure_only"], series["rigid_plastic_reference_m"] = pressure_only, reference
    for k in range(passes):
        rows.append(_check("multipass", f"{soil_id} without shear, pass {k}: rigid-plastic Bekker series",
                           "sinkage_m", pressure_only[k]["sinkage_m"], reference[k],
                           _rel(pressure_only[k]["sinkage_m"], reference[k]), LIMITS["multipass"], "m"))
    return rows, series


# -- 5. bulldozing ---------------------------------------------------------------------------------------------
LRV = {"radius_m": 0.4065, "width_m": 0.229, "phi_deg": 33.0, "cohesion_Pa": 170.0, "unit_weight_N_per_m3": 2472.0,
       "K_c": 33.37, "K_gamma": 72.77}
LRV_SOURCE = ("Bekker (1956), Theory of Land Locomotion, bulldozing resistance of a wheel, with the coefficients "
              "of the Apollo LRV example (lunar soil, phi 33 deg: K_c 33.37, K_gamma 72.77), as reproduced by Li & "
              "Bingham (NASA, 2022, NTRS 20220010732)")


def bekker_bulldozing_resistance(z, diameter, width, cohesion, phi_deg, unit_weight, K_c, K_gamma):
    """R_b = b sin(a+phi)/(2 sin a cos phi) (2 z c K_c + gamma z^2 K_gamma) + l0^3 gamma/3 (pi/2 - phi)
    + c l0^2 (1 + tan(pi/4 + phi/2)), a = acos(1 - 2z/D), l0 = z tan^2(pi/4 - phi/2) (Bekker 1956)."""
    phi = math.radians(phi_deg)
    alpha = math.acos(1.0 - 2.0 * z / diameter)
    l0 = z * math.tan(math.pi / 4 - phi / 2) ** 2
    return (width * math.sin(alpha + phi) / (2 * math.sin(alpha) * math.cos(phi))
            * (2 * z * cohesion * K_c + unit_weight * z * z * K_gamma)
            + l0 ** 3 * unit_weight / 3 * (math.pi / 2 - phi) + cohesion * l0 ** 2 * (1 + math.tan(math.pi / 4 + phi / 2)))


def held_wheel_compaction(sinkage_m, flow_fraction, spacing_m=0.01, travel_m=0.6, omega=0.5, h=1e-3) -> float:
    """Mean horizontal soil force of the pressure (compaction resistance, N) on the LRV wheel held at a
    fixed sinkage and rolled without slip over lunar soil; ``flow_fraction`` None: no bulldozing."""
    from contact_slaves.scm import ScmParameters, ScmSlave
    from cosim.contract import WheelSpec, WheelState
    from cosim.slave import SlaveProxy
    from cosim.terrain import flat_terrain

    soil = dataclasses.replace(soil_presets()["lunar_nominal_bekker"], friction_angle_deg=LRV["phi_deg"],
                               cohesion_Pa=LRV["cohesion_Pa"])
    radius = LRV["radius_m"]
    terrain = flat_terrain((0.0, travel_m + 1.3), (-0.3, 0.3), spacing_m, soil=soil)
    params = ScmParameters(bulldozing=flow_fraction is not None, bulldozing_flow_fraction=flow_fraction or 0.0)
    proxy = SlaveProxy("lrv", ScmSlave(params))
    proxy.setup(WheelSpec("lrv", radius, LRV["width_m"], 5.0, 0, 0.0, supported_mass_kg=160.0,
                          gravity_m_per_s2=1.62), terrain)
    proxy.start(0.0)
    compaction = proxy.diagnostic_names.index("compaction_resistance_N")
    speed, n_steps, values = omega * radius, int(travel_m / (omega * radius) / h), []
    for k in range(n_steps):
        t = k * h
        c, s = math.cos(omega * t), math.sin(omega * t)
        state = WheelState("lrv", t, np.array([0.5 + speed * t, 0.0, radius - sinkage_m]),
                           np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]), np.array([speed, 0.0, 0.0]),
                           np.array([0.0, omega, 0.0]))
        result = proxy.do_step(t, h, state)
        terrain.commit()
        if k >= n_steps // 2:
            values.append(result.diagnostics[compaction])
    return float(np.mean(values))


def bulldozing(sinkages, fractions) -> tuple[list[dict], dict]:
    rows, table = [], {}
    for z in sinkages:
        reference = bekker_bulldozing_resistance(z, 2 * LRV["radius_m"], LRV["width_m"], LRV["cohesion_Pa"],
                                                 LRV["phi_deg"], LRV["unit_weight_N_per_m3"], LRV["K_c"], LRV["K_gamma"])
        plain = held_wheel_compaction(z, None)
        for f in fractions:
            resistance = held_wheel_compaction(z, f) - plain
            table[(z, f)] = (resistance, reference)
            rows.append(_check("bulldozing", f"LRV wheel held at {1000 * z:.1f} mm, flow fraction {f:g}",
                               "bulldozing_resistance_N", resistance, reference, _rel(resistance, reference), None, "N"))
    return rows, table


# -- 6. published experiment -----------------------------------------------------------------------------------
def published(runner: RigRunner, name="ding2011_smooth_wheel", slips=None) -> tuple[list[dict], dict]:
    data_set = yaml.safe_load((DATA_DIR / f"{name}.yaml").read_text())
    measured = data_set["measured"]
    wheel = {**data_set["wheel"], "mass_kg": 2.0}
    data = rig_data(data_set["soil"], {"bekker": {"type": "bekker"}, "scm": {"type": "scm"}},
                    load_N=data_set["vertical_load_N"], wheel=wheel, gravity_m_per_s2=data_set["gravity_m_per_s2"])
    rows, curves = [], {"measured": measured, "bekker": [], "scm": []}
    for k, slip in enumerate(measured["slip"]):
        if slips is not None and slip not in slips:
            continue
        for tier in ("bekker", "scm"):
            row = runner.run(data, tier, slip)[0]
            curves[tier].append(row)
            for quantity in ("drawbar_pull_N", "torque_Nm", "sinkage_m"):
                reference = measured[quantity][k]
                rows.append(_check("published", f"{name}, {tier}, s = {slip:.1f}", quantity, row[quantity], reference,
                                   row[quantity] - reference, None))
    return rows, {"curves": curves, "source": data_set["source"]}


# -- report ------------------------------------------------------------------------------------------------------
def run_validation(out_dir, quick: bool = False, progress: bool = True) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runner = RigRunner(out, 0.5 if quick else 1.0)
    wall0 = time.perf_counter()
    sections = {}

    def step(name, fn, *args):
        if progress:
            print(f"validation: {name}", flush=True)
        sections[name] = fn(*args)

    soils = ("lunar_nominal_bekker",) if quick else CONSISTENCY_SOILS
    step("closed forms", closed_form_checks)
    step("consistency", consistency, runner, soils, (0.3,) if quick else SLIPS)
    step("formulation", formulations, runner, () if quick else soils)
    step("grid", grid_convergence, runner, soils)
    step("multipass", multipass, runner, 2 if quick else 5)
    step("bulldozing", bulldozing, (0.0181,) if quick else (0.01, 0.0181, 0.03), (0.5,) if quick else (0.25, 0.5, 1.0))
    step("published", published, runner, "ding2011_smooth_wheel", (0.2,) if quick else None)
    rows = (sections["closed forms"] + sections["consistency"][0] + sections["formulation"] + sections["grid"]
            + sections["multipass"][0] + sections["bulldozing"][0] + sections["published"][0])
    wall = time.perf_counter() - wall0
    figures = _plots(out, sections)
    (out / "validation.md").write_text(_markdown(rows, sections, figures, wall, runner, quick))
    result = {"rows": rows, "wall_time_s": wall, "rig_runs": runner.count, "figures": figures,
              "failed": [r for r in rows if r["verdict"] == "FAIL"]}
    (out / "validation.json").write_text(json.dumps(result, indent=2, default=float))
    return result


def _fmt(value):
    if isinstance(value, str):
        return value
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.4g}"


def _table(rows, error_label="error"):
    lines = [f"| case | quantity | value | reference | {error_label} | limit | verdict |",
             "|---|---|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['quantity']} | {_fmt(r['value'])} | {_fmt(r['reference'])} | "
                     f"{_fmt(r['error'])} | {_fmt(r['limit'])} | {r['verdict']} |")
    return lines


def _markdown(rows, sections, figures, wall, runner, quick):
    def part(name):
        return [r for r in rows if r["section"] == name]

    failed = [r for r in rows if r["verdict"] == "FAIL"]
    passed = [r for r in rows if r["verdict"] == "pass"]
    lines = ["# Validation of the soil tiers" + (" (quick subset)" if quick else ""), "",
             f"{len(passed)} checks pass, {len(failed)} fail, "
             f"{len([r for r in rows if r['verdict'] == 'info'])} are informative (no limit). {runner.count} rig "
             f"runs, {wall:.0f} s wall time in all. Errors are relative (value/reference - 1) unless the unit "
             "column says (abs); multipass ordering checks count 1 when the order is violated.", "",
             "Rig: smooth wheel R = b = 0.125 m, 2 kg, dead weight 245 N (Earth gravity), 1 rad/s, slip imposed by "
             "the carriage speed, 1 ms steps, 10 mm grid unless stated, window means after "
             f"{0.3 * runner.window_scale:g} m of settling over {0.2 * runner.window_scale:g} m of travel. SCM without "
             "soil displacement (bulldozing and erosion off) where the single-point Bekker tier (which has none) is "
             "the reference.", "",
             "## 1. Closed forms", ""] + _table(part("closed forms")) + [
             "", "## 2. Traction consistency between the tiers (SCM with its defaults vs single-point Bekker)", "",
             f"Limits: sinkage within {LIMITS['sinkage']:.0%}, |delta DP/W| <= {LIMITS['dp_over_w']}, torque within "
             f"{LIMITS['torque']:.0%}. Figures: " + ", ".join(f for f in figures if f.startswith("consistency")) + ".",
             ""] + _table(part("consistency")) + [
             "", "### SCM formulation options at 20 % slip (same rig, against the Bekker tier)", "",
             "`terrain_normal` is Chrono's choice (pressure along the terrain normal on the projected area); "
             "`node_time` integrates the slip velocity over the node's own time in contact (Chrono) instead of "
             "the Wong-Reece rim travel; `elastic 2e8 Pa/m` is a fixed unloading stiffness instead of the "
             "coupling's cap (it lets the soil rebound behind the bottom).", ""] + _table(part("formulation")) + [
             "", "## 3. Grid convergence of SCM", "", f"Limit: {LIMITS['grid']:.0%} between a 10 mm and a 5 mm grid.",
             ""] + _table(part("grid")) + [
             "", "## 4. Multipass", "",
             "Five SCM wheels in one rut, 0.4 m apart, same slip and load; and the same soil without shear strength "
             "against the rigid-plastic Bekker series (rigid reloading, flat rut floor, no rebound; computed by "
             "quadrature in this run). SCM's unloading stiffness is the coupling's cap (m_eff (0.3/h)^2 / A), so "
             f"its soil rebounds by p/K_e behind the bottom; limit {LIMITS['multipass']:.0%}. Figure: multipass.png.",
             ""] + _table(part("multipass")) + [
             "", "## 5. Bulldozing", "", f"Reference: {LRV_SOURCE}. SCM value: the extra horizontal force of the "
             "normal pressure (compaction resistance) that the pile adds on the LRV wheel (D = 0.813 m, b = 0.229 m) "
             "held at fixed sinkage and rolled without slip, against the same run without bulldozing. Figure: "
             "bulldozing.png.", ""] + _table(part("bulldozing")) + [
             "", "## 6. Published experiment", "", f"Source: {sections['published'][1]['source']}; numbers in "
             "cosim_app/presets/validation/ding2011_smooth_wheel.yaml (a third party's reading of the published figure, "
             "approximate). Both tiers with their defaults (SCM with bulldozing). Error: value - measured. Figure: "
             "published.png.", ""] + _table(part("published"), "value - measured") + [""]
    if failed:
        lines += ["## Checks that fail", ""] + [f"* {r['section']}: {r['case']}, {r['quantity']}: {_fmt(r['value'])} "
                                               f"against {_fmt(r['reference'])} (error {_fmt(r['error'])}, limit "
                                               f"{_fmt(r['limit'])})" for r in failed] + [""]
    return "\n".join(lines)


def _plots(out: Path, sections) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for soil_id, c in sections["consistency"][1].items():
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
        for tier, style in (("bekker", "o-"), ("scm", "s--")):
            axes[0].plot(c["slip"], [r["dp_over_w"] for r in c[tier]], style, label=tier)
            axes[1].plot(c["slip"], [r["torque_over_wr"] for r in c[tier]], style, label=tier)
            axes[2].plot(c["slip"], [1000 * r["sinkage_m"] for r in c[tier]], style, label=tier)
        for axis, label in zip(axes, ("DP / W", "T / (W R)", "sinkage (mm)")):
            axis.set_xlabel("slip")
            axis.set_ylabel(label)
            axis.grid(alpha=0.3)
        axes[0].legend()
        fig.suptitle(f"{soil_id}: smooth wheel, 245 N, first pass")
        fig.tight_layout()
        name = f"consistency_{soil_id}.png"
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        files.append(name)
    series = sections["multipass"][1]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for history in ("kept", "reset"):
        rows = series[history]
        axes[0].plot(range(len(rows)), [r["dp_over_w"] for r in rows], "o-", label=f"shear {history}")
        axes[1].plot(range(len(rows)), [1000 * r["sinkage_m"] for r in rows], "o-", label=f"shear {history}")
    axes[1].plot(range(len(series["pressure_only"])), [1000 * r["sinkage_m"] for r in series["pressure_only"]], "s--",
                 label="no shear strength")
    axes[1].plot(range(len(series["rigid_plastic_reference_m"])), [1000 * z for z in series["rigid_plastic_reference_m"]],
                 "k:", label="rigid-plastic Bekker series")
    for axis, label in zip(axes, ("DP / W", "sinkage below undisturbed (mm)")):
        axis.set_xlabel("pass")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        axis.legend()
    fig.tight_layout()
    fig.savefig(out / "multipass.png", dpi=100)
    plt.close(fig)
    files.append("multipass.png")
    table = sections["bulldozing"][1]
    fig, axis = plt.subplots(figsize=(6, 4))
    sinkages = sorted({z for z, _ in table})
    reference = {z: ref for (z, _), (_, ref) in table.items()}
    axis.plot([1000 * z for z in sinkages], [reference[z] for z in sinkages], "k-o", label="Bekker's R_b")
    for f in sorted({f for _, f in table}):
        axis.plot([1000 * z for z in sinkages], [table[(z, f)][0] for z in sinkages], "s--", label=f"SCM, flow {f:g}")
    axis.set_xlabel("sinkage (mm)")
    axis.set_ylabel("bulldozing resistance (N)")
    axis.grid(alpha=0.3)
    axis.legend()
    fig.tight_layout()
    fig.savefig(out / "bulldozing.png", dpi=100)
    plt.close(fig)
    files.append("bulldozing.png")
    curves = sections["published"][1]["curves"]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    measured = curves["measured"]
    for axis, quantity, scale, label in zip(axes, ("drawbar_pull_N", "torque_Nm", "sinkage_m"), (1, 1, 1000),
                                            ("drawbar pull (N)", "torque (N m)", "sinkage (mm)")):
        axis.plot(measured["slip"], [scale * v for v in measured[quantity]], "ko", label="measured (Ding 2011)")
        for tier, style in (("bekker", "-"), ("scm", "--")):
            axis.plot([r["slip_set"] for r in curves[tier]], [scale * r[quantity] for r in curves[tier]], style,
                      label=tier)
        axis.set_xlabel("slip")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / "published.png", dpi=100)
    plt.close(fig)
    files.append("published.png")
    return files
