"""Plausibility guards: input that parses but means nothing, and run states that mean nothing.

At validation time (pure functions over a parsed scenario or rig): an input the models cannot resolve
is a ConfigError naming its YAML key (exit 2); an input that is plausible but suspect is a warning, a
one-line ``<key path>: <message>`` string (the Scenario's and RigSpec's ``warnings``).

At run time ``PlausibilityGuard`` (an orchestrator observer) watches every wheel and the chassis. Each
check has a policy, set in the YAML's top-level ``checks:`` mapping: ``stop`` (a SimulationError naming
the wheel, the time and the values: exit 3, the results up to then kept), ``warn`` (logged once per
wheel and check, and kept in ``warnings``) or ``off``.
"""
from __future__ import annotations

import functools
import logging
import math
import re
from pathlib import Path

import numpy as np
import yaml

from cosim._jit import njit
from cosim.errors import ConfigError, SimulationError
from cosim.terrain import SoilParameters, bilinear_surface

# -- validation time: geometry ----------------------------------------------------------------------------


def check_wheel_geometry(geometry: dict, key_path) -> None:
    """A grouser at least as tall as the radius: the wheel would be all grouser (and SCM's and Bekker's
    grouser plates would reach through the axle)."""
    if geometry["grouser_height_m"] >= geometry["radius_m"]:
        raise ConfigError(key_path("grouser_height_m"),
                          f"{geometry['grouser_height_m']:g} m is not below radius_m = {geometry['radius_m']:g} m")


def check_extent(terrain, geometry: dict, what: str) -> None:
    """The terrain must hold a wheel's footprint (2R along x, the width along y)."""
    if terrain.type == "height_map":  # its extent is known once the file is read (cosim_app.scenario)
        return
    for key, size, name in (("x_range_m", 2 * geometry["radius_m"], "diameter"),
                            ("y_range_m", geometry["width_m"], "width")):
        low, high = getattr(terrain, key)
        if high - low < size:
            raise ConfigError(f"terrain.{key}", f"the terrain spans {high - low:g} m, less than the {name} "
                                                f"({size:g} m) of {what}")


def check_scm_grid(spacing_m: float, geometry: dict, what: str) -> list[str]:
    """SCM on a grid it cannot resolve the wheel on: an error; coarser than the grousers: a warning.

    contact_slaves/scm.py deforms a node only where the wheel's bottom passes below the surface at the
    node itself (the node's cell counts with the part the wheel covers, but the rut is made at the
    node). With a spacing above the wheel's width a wheel between two node columns has no node under
    it: its load and its rut go to columns outside its track; with a spacing above the diameter no node
    need lie under the rim at all (the wheel falls between nodes). Grousers are made at least one
    spacing thick (so their tips are not lost between nodes): at a spacing above the grouser pitch
    2 pi R / count the plates merge into a thicker rim and their thrust is lost.
    """
    radius, width = geometry["radius_m"], geometry["width_m"]
    for size, name in ((width, "width_m"), (2 * radius, "diameter 2 radius_m")):
        if spacing_m > size:
            raise ConfigError("terrain.spacing_m", f"{spacing_m:g} m is coarser than the {name} ({size:g} m) of "
                                                   f"{what}: SCM deforms the terrain at the nodes under the wheel, "
                                                   f"and a wheel can sit between nodes; at most {size:g} m")
    count, height = geometry["grouser_count"], geometry["grouser_height_m"]
    if count > 0 and height > 0:
        pitch = 2 * math.pi * radius / count
        if spacing_m > pitch:
            return [f"terrain.spacing_m: {spacing_m:g} m is coarser than the grouser pitch 2 pi R / grouser_count = "
                    f"{pitch:.4g} m of {what}: SCM makes a grouser at least one spacing thick, so the grousers "
                    f"merge into a thicker rim"]
    return []


# -- validation time: soil ----------------------------------------------------------------------------------
SOILS_FILE = Path(__file__).parent / "presets" / "soils.yaml"
SOILS_FILE_NAME = "cosim_app/presets/soils.yaml"
# SoilParameters field -> soils.yaml key; only the parameters every published set there gives (K is given by
# three of them, too few for a range)
_SOIL_KEYS = {"k_c_N_per_m_n1": "kc_N_per_m_n1", "k_phi_N_per_m_n2": "kphi_N_per_m_n2", "n": "n",
              "cohesion_Pa": "c_Pa", "friction_angle_deg": "phi_deg"}
# the seed paper's Table 1 gives these (its k_phi is below every set of the file); the rest are defaults
_TABLE1_KEYS = ("k_c_N_per_m_n1", "k_phi_N_per_m_n2", "n", "friction_angle_deg")


@functools.lru_cache(maxsize=1)
def published_soil_ranges() -> tuple[dict[str, tuple[float, float]], str]:
    """(field -> (min, max) over the published sets, the sets' description with their sources)."""
    soils = yaml.safe_load(SOILS_FILE.read_text(encoding="utf-8"))["soils"]
    table1 = SoilParameters()
    ranges = {}
    for field_name, key in _SOIL_KEYS.items():
        values = [float(s[key]) for s in soils]
        if field_name in _TABLE1_KEYS:
            values.append(getattr(table1, field_name))
        ranges[field_name] = (min(values), max(values))
    # c = 0 is the usual idealisation of a dry sand (Wong's sands have ~1 kPa): not a slip worth a warning
    ranges["cohesion_Pa"] = (0.0, ranges["cohesion_Pa"][1])
    sources = list(dict.fromkeys(_short_source(s["source"]) for s in soils))
    about = (f"the {len(soils)} published soils in {SOILS_FILE_NAME} ({', '.join(sources)}) and the seed paper's "
             f"Table 1")
    return ranges, about


def _short_source(source: str) -> str:
    """'Wong, Theory of Ground Vehicles, 4th ed. (2008), Table 2.3' -> 'Wong 2008'."""
    author = re.split(r",|\(", source)[0].strip()
    year = re.search(r"\b(1[89]\d\d|20\d\d)\b", source)
    return f"{author} {year.group(1)}" if year else author


def soil_warnings(soil: SoilParameters, soil_path: str) -> list[str]:
    """A warning for every parameter outside the range of the published soils (a typo or a unit slip,
    e.g. k_phi in kN; a soil unlike any measured one is possible, but should be a choice)."""
    ranges, about = published_soil_ranges()
    warnings = []
    for field_name, (low, high) in ranges.items():
        value = getattr(soil, field_name)
        if not low <= value <= high:
            warnings.append(f"{soil_path}.{field_name}: {field_name} = {value:g} is outside {low:g} to {high:g}, "
                            f"the range of {about}")
    return warnings


# -- validation time: a scenario and a rig ------------------------------------------------------------------
def _geometry_key(source: dict, index: int):
    """key -> the YAML path a rover wheel's geometry value came from (the wheel or the defaults)."""
    rover = source.get("rover") or {}
    wheels = rover.get("wheels") or []
    own = wheels[index] if index < len(wheels) and isinstance(wheels[index], dict) else {}
    return lambda key: f"rover.wheels[{index}].{key}" if key in own else f"rover.wheel_defaults.{key}"


def _wheel_soil_path(source: dict, index: int) -> str:
    rover = source.get("rover") or {}
    wheels = rover.get("wheels") or []
    own = (wheels[index] if index < len(wheels) and isinstance(wheels[index], dict) else {}).get("contact") or {}
    return f"rover.wheels[{index}].contact.soil" if "soil" in own else "rover.wheel_defaults.contact.soil"


def _unique(items: list[str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(items))


def check_scenario(scenario) -> tuple[str, ...]:
    """Raise ConfigError for a meaningless scenario; return its warnings."""
    warnings = soil_warnings(scenario.terrain.soil, "terrain.soil")
    for i, w in enumerate(scenario.wheels):
        what = f"wheel {w.wheel_id!r}"
        check_wheel_geometry(w.geometry, _geometry_key(scenario.source, i))
        check_extent(scenario.terrain, w.geometry, what)
        if w.contact.type == "scm":
            warnings += check_scm_grid(scenario.terrain.spacing_m, w.geometry, f"{what} (scm)")
        if w.contact.soil is not None:
            warnings += soil_warnings(w.contact.soil, _wheel_soil_path(scenario.source, i))
    return _unique(warnings)


def check_rig(terrain, wheel: dict, tiers: dict, source: dict) -> tuple[str, ...]:
    """The same for a rig file: its one wheel geometry, every tier's contacts (``tiers``: name -> contacts)."""
    check_wheel_geometry(wheel, lambda key: f"rig.wheel.{key}")
    check_extent(terrain, wheel, "the rig wheel")
    warnings = soil_warnings(terrain.soil, "terrain.soil")
    raw_tiers = ((source.get("rig") or {}).get("tiers")) or {}
    for name, contacts in tiers.items():
        listed = isinstance(raw_tiers.get(name), list)
        for k, contact in enumerate(contacts):
            path = f"rig.tiers.{name}[{k}]" if listed else f"rig.tiers.{name}"
            if contact.type == "scm":
                warnings += check_scm_grid(terrain.spacing_m, wheel, f"the rig wheel ({path}, scm)")
            if contact.soil is not None:
                warnings += soil_warnings(contact.soil, f"{path}.soil")
    return _unique(warnings)


# -- run-time policies ----------------------------------------------------------------------------------------
POLICIES = ("stop", "warn", "off")
# check name -> default policy (README: "Run-time checks")
CHECKS = {
    "below_surface_no_contact": "stop",  # a wheel centre below the terrain surface, no contact force
    "sinkage_beyond_radius": "warn",  # the reported sinkage exceeds the wheel radius
    "wheel_load_sign": "warn",  # wheel_load_N and the force along the surface normal disagree in sign
    "chassis_in_terrain": "stop",  # a chassis corner below the terrain surface (the chassis has no contact)
}


def read_checks(section) -> dict[str, str]:
    """The top-level ``checks:`` mapping (a config._Section): check name -> policy, defaults filled in."""
    policies = dict(CHECKS)
    for name in section.data:
        if name not in CHECKS:
            raise ConfigError(section.key_path(name), f"unknown check; checks: {', '.join(CHECKS)}")
        policies[name] = section.string(name, choices=POLICIES)
    section.done()
    return policies


# -- run time -------------------------------------------------------------------------------------------------
@njit
def deepest_below_surface(heights, x_min, y_min, spacing, points):
    """(index, depth below the surface) of the deepest of ``points`` (k x 3) over the grid; depth <= 0: none."""
    nx, ny = heights.shape
    x_max, y_max = x_min + (nx - 1) * spacing, y_min + (ny - 1) * spacing
    best, deepest = -1, -math.inf
    for k in range(points.shape[0]):
        x, y = points[k, 0], points[k, 1]
        if x_min <= x <= x_max and y_min <= y <= y_max:
            depth = bilinear_surface(heights, x_min, y_min, spacing, x, y)[0] - points[k, 2]
            if depth > deepest:
                best, deepest = k, depth
    return best, deepest


# The guarded conditions are states that last (a wheel fallen through the soil, a flipped chassis, a sign
# convention, a sinkage past the radius), not events of one step: looking every 50th step (50 ms at 1 ms)
# finds them long before a result means anything, at a fiftieth of the cost (measured about 95 us per look
# at the paper rover's two wheels and chassis in a run: 9 us per step, 5 % of its macro step, when looking
# every 10th step).
CHECK_EVERY_STEPS = 50
# "no contact": a force this small (N) is no force; any working contact with the centre below the surface
# carries the wheel with many newtons
_NO_FORCE_N = 1e-6


def _diagnostic(result, index: dict[str, int], name: str):
    k = index.get(name)
    return None if k is None else float(result.diagnostics[k])


class PlausibilityGuard:
    """Run-time checks of every wheel (and of the chassis, if the master has ``chassis_corners_m``).

    ``radii_m`` maps wheel id -> radius; ``diagnostic_names`` wheel id -> its slave's diagnostic names (the
    sinkage and load checks read ``sinkage_m`` and ``wheel_load_N`` where a slave reports them);
    ``policies`` maps check name -> stop|warn|off (CHECKS); ``warnings`` starts with ``initial_warnings``
    (the input's) and collects the run's, one line each. Reads the states and results only: results do not
    change.
    """

    def __init__(self, terrain, radii_m: dict[str, float], diagnostic_names: dict[str, tuple[str, ...]],
                 policies: dict[str, str] | None = None, initial_warnings=()):
        self.terrain, self.radii_m = terrain, dict(radii_m)
        self._index = {w: {name: k for k, name in enumerate(names)} for w, names in diagnostic_names.items()}
        self.policies = {**CHECKS, **(policies or {})}
        self.warnings: list[str] = list(initial_warnings)
        self._warned: set[tuple[str, str]] = set()
        self._log = logging.getLogger("cosim")
        self.every_n_steps = CHECK_EVERY_STEPS  # the orchestrator calls it on these steps (and the final one)

    def on_step(self, n, t_s, states, results, master) -> None:
        if n % CHECK_EVERY_STEPS:
            return
        for state, result in zip(states, results):
            self._check_wheel(t_s, state, result)
        if self.policies["chassis_in_terrain"] != "off" and hasattr(master, "chassis_corners_m"):
            self._check_chassis(t_s, master.chassis_corners_m())

    def close(self, error) -> None:
        pass

    def _surface(self, x, y):
        tr = self.terrain
        return bilinear_surface(tr.heights, tr.x_min_m, tr.y_min_m, tr.spacing_m, float(x), float(y))

    def _check_wheel(self, t_s, state, result) -> None:
        wid, radius = state.wheel_id, self.radii_m[state.wheel_id]
        x, y, z = state.position_m.tolist()
        h, nx, ny, nz = self._surface(x, y)
        fx, fy, fz = result.wrench.force_N.tolist()
        force = math.sqrt(fx * fx + fy * fy + fz * fz)
        if z < h and force < _NO_FORCE_N:
            self._report("below_surface_no_contact", wid, t_s,
                         f"centre {h - z:.4g} m below the terrain surface (z={z:.4g} m, surface {h:.4g} m at "
                         f"x={x:.4g} m, y={y:.4g} m) with no contact force: the contact lost the wheel")
        index = self._index.get(wid, {})
        sinkage = _diagnostic(result, index, "sinkage_m")
        if sinkage is not None and sinkage > radius:
            self._report("sinkage_beyond_radius", wid, t_s,
                         f"sinkage {sinkage:.4g} m beyond the radius {radius:g} m (the soil cannot carry the wheel; "
                         f"Bekker-Wong is undefined there)")
        load = _diagnostic(result, index, "wheel_load_N")
        normal_force = fx * nx + fy * ny + fz * nz
        # only where the force is mostly normal, so that the surface normal is the contact's
        if (load is not None and load * normal_force < 0 and abs(load) > _NO_FORCE_N
                and abs(normal_force) >= 0.5 * force):
            self._report("wheel_load_sign", wid, t_s,
                         f"wheel_load_N = {load:.4g} N but the force along the surface normal is "
                         f"{normal_force:.4g} N (a sign convention?)")

    def _check_chassis(self, t_s, corners) -> None:
        tr = self.terrain
        k, depth = deepest_below_surface(tr.heights, tr.x_min_m, tr.y_min_m, tr.spacing_m, np.asarray(corners, float))
        if depth > 0.0:
            x, y, z = corners[k]
            self._report("chassis_in_terrain", None, t_s,
                         f"a corner {depth:.4g} m inside the terrain (x={x:.4g} m, y={y:.4g} m, z={z:.4g} m); the "
                         f"chassis has no contact (flipped or bellied out?)")

    def _report(self, check: str, wheel_id: str | None, t_s: float, message: str) -> None:
        """``message`` about the wheel (None: the chassis) at t_s, by the check's policy."""
        policy = self.policies[check]
        if policy == "off":
            return
        who = "chassis" if wheel_id is None else f"wheel {wheel_id!r}"
        line = f"{check}: {who} at t={t_s:.6g} s: {message}"
        if policy == "stop":
            raise SimulationError(f"{line} (checks.{check}: stop; set it to warn or off to go on)")
        if (wheel_id, check) not in self._warned:
            self._warned.add((wheel_id, check))
            self.warnings.append(line)
            self._log.warning("%s", line)
