"""YAML scenarios: reading and checking them, with errors that name the key path.

Every value is checked where it is read (``_Section``): a missing field, a wrong type, a zero or
negative physical parameter or an unknown key raises :class:`ConfigError` whose message starts with
the key path, e.g. ``rover.wheels[1].contact.stiffness_N_per_m: must be > 0, got -5``. Only the
safe loader is used (yaml.SafeLoader, refusing duplicate keys). The contract between this module and the physics is plain data: soil,
terrain and rover parameters, and per wheel a contact type with its parameter values.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from cosim.errors import ConfigError
from .plausibility import check_scenario, read_checks
from cosim.terrain import SoilParameters

GRAVITY_PRESETS_M_PER_S2 = {"earth": 9.81, "moon": 1.62, "mars": 3.71}
TERRAIN_TYPES = ("flat", "ramp", "height_map")

# Numeric parameters that may be negative (positions, signed rates and torques); all others must be
# >= 0, and those in _STRICTLY_POSITIVE must be > 0.
_SIGNED = {"height_m", "ramp_start_x_m", "start_x_m", "start_y_m", "angular_velocity_rad_per_s", "torque_Nm",
           "initial_speed_m_per_s", "ramp_angle_deg", "t0_s", "mount_position_m", "origin_m", "track_y_m",
           "drawbar_loads_N"}
_MAX_90 = {"friction_angle_deg", "repose_angle_deg"}
_STRICTLY_POSITIVE = {
    "end_time_s", "communication_step_s", "spacing_m", "radius_m", "width_m", "mass_kg", "chassis_mass_kg",
    "k_phi_N_per_m_n2", "n", "shear_modulus_K_m", "density_kg_per_m3", "stiffness_N_per_m",
    "friction_regularization_m_per_s", "slip_speed_eps_m_per_s", "servo_gain_Nm_s_per_rad", "torque_limit_Nm",
    "gravity_m_per_s2", "effective_mass_kg", "spectral_radius", "newton_relative_tolerance", "repose_angle_deg",
    "elastic_modulus_Pa_per_m", "grouser_thickness_m", "stiffness_per_step", "vertical_load_N", "slider_mass_kg",
    "horizontal_carriage_mass_kg", "pass_spacing_m", "settle_travel_m", "average_travel_m", "settle_s", "average_s"}
_MAX_ONE = {"restitution", "position_correction", "spectral_radius", "rebound_ratio"}


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a mapping", type(None): "nothing"}.get(type(value), type(value).__name__)


class _Section:
    """A mapping read key by key; ``done()`` rejects the keys nobody asked for."""

    def __init__(self, data, path: str):
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(path or "<top level>", f"expected a mapping, got {_type_name(data)}")
        self.data, self.path, self.known = data, path, set()

    def key_path(self, key) -> str:
        return f"{self.path}.{key}" if self.path else str(key)

    def has(self, key) -> bool:
        self.known.add(key)
        return key in self.data

    def raw(self, key, default=dataclasses.MISSING):
        self.known.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                raise ConfigError(self.key_path(key), "missing required field")
            return default
        return self.data[key]

    def number(self, key, default=dataclasses.MISSING) -> float:
        value = self.raw(key, default)
        return check_number(value, self.key_path(key), key)

    def integer(self, key, default=dataclasses.MISSING, minimum=0) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(self.key_path(key), f"expected an integer, got {_type_name(value)} {value!r}")
        if value < minimum:
            raise ConfigError(self.key_path(key), f"must be >= {minimum}, got {value}")
        return value

    def boolean(self, key, default=dataclasses.MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise ConfigError(self.key_path(key), f"expected true or false, got {_type_name(value)} {value!r}")
        return value

    def string(self, key, default=dataclasses.MISSING, choices=None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise ConfigError(self.key_path(key), f"expected a string, got {_type_name(value)} {value!r}")
        if choices is not None and value not in choices:
            raise ConfigError(self.key_path(key), f"unknown value {value!r}; expected one of {', '.join(choices)}")
        return value

    def vector(self, key, length, default=dataclasses.MISSING) -> tuple[float, ...]:
        value = self.raw(key, default)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise ConfigError(self.key_path(key), f"expected a list of {length} numbers, got {value!r}")
        return tuple(check_number(v, f"{self.key_path(key)}[{i}]", key) for i, v in enumerate(value))

    def section(self, key, required=False) -> "_Section":
        return _Section(self.raw(key, dataclasses.MISSING if required else {}), self.key_path(key))

    def sections(self, key) -> list["_Section"]:
        value = self.raw(key)
        if not isinstance(value, list) or not value:
            raise ConfigError(self.key_path(key), f"expected a non-empty list, got {_type_name(value)}")
        return [_Section(item, f"{self.key_path(key)}[{i}]") for i, item in enumerate(value)]

    def done(self) -> None:
        unknown = [k for k in self.data if k not in self.known]
        if unknown:
            known = ", ".join(sorted(self.known)) or "none"
            raise ConfigError(self.key_path(unknown[0]), f"unknown key; known keys here: {known}")


def check_number(value, path: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, f"expected a number, got {_type_name(value)} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(path, f"must be finite, got {value}")
    if name in _STRICTLY_POSITIVE and value <= 0:
        raise ConfigError(path, f"must be > 0, got {value:g}")
    if name not in _SIGNED and value < 0:
        raise ConfigError(path, f"must be >= 0, got {value:g}")
    if name in _MAX_ONE and value > 1:
        raise ConfigError(path, f"must be <= 1, got {value:g}")
    if name in _MAX_90 and not value < 90:
        raise ConfigError(path, f"must be below 90 deg, got {value:g}")
    return value


def read_dataclass(section: _Section, cls, base=None):
    """Fill dataclass ``cls`` from ``section``: every key must be a field, values typed like the defaults."""
    base = base or cls()
    values = {}
    for f in dataclasses.fields(cls):
        if not section.has(f.name):
            continue
        default = getattr(base, f.name)
        if isinstance(default, bool):
            values[f.name] = section.boolean(f.name)
        elif isinstance(default, int):
            values[f.name] = section.integer(f.name)
        elif isinstance(default, str):
            values[f.name] = section.string(f.name, choices=f.metadata.get("choices"))
        else:  # float or None (optional number)
            values[f.name] = section.number(f.name)
    section.done()
    return dataclasses.replace(base, **values)


# -- soil --------------------------------------------------------------------------------------------
def soil_presets() -> dict[str, SoilParameters]:
    """The paper's Table 1 soil plus the published sets in presets/soils.yaml (Wong, Bekker, Ishigami)."""
    presets = {"paper_table1": SoilParameters()}
    text = (Path(__file__).parent / "presets" / "soils.yaml").read_text()
    default = SoilParameters()
    for entry in yaml.safe_load(text)["soils"]:
        presets[entry["id"]] = SoilParameters(
            k_c_N_per_m_n1=entry["kc_N_per_m_n1"], k_phi_N_per_m_n2=entry["kphi_N_per_m_n2"], n=entry["n"],
            cohesion_Pa=entry["c_Pa"], friction_angle_deg=entry["phi_deg"],
            shear_modulus_K_m=entry["K_m"] if entry["K_m"] is not None else default.shear_modulus_K_m)
    return presets


def read_soil(section: _Section, base: SoilParameters | None = None) -> SoilParameters:
    if section.has("preset"):
        presets = soil_presets()
        base = presets[section.string("preset", choices=sorted(presets))]
    return read_dataclass(section, SoilParameters, base or SoilParameters())


# -- scenario ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SimulationSettings:
    end_time_s: float = 20.0
    communication_step_s: float = 1e-3
    master_substeps: int = 1
    integrator: str = "generalized_alpha"
    spectral_radius: float = 0.8
    newton_relative_tolerance: float = 1e-6
    record_every_steps: int = 10
    t0_s: float = 0.0

    @property
    def n_steps(self) -> int:
        return int(round((self.end_time_s - self.t0_s) / self.communication_step_s))


@dataclass(frozen=True)
class TerrainSpec:
    type: str
    x_range_m: tuple[float, float]
    y_range_m: tuple[float, float]
    spacing_m: float
    soil: SoilParameters
    height_m: float = 0.0
    ramp_start_x_m: float = 0.0
    ramp_angle_deg: float = 0.0
    file: str = ""


@dataclass(frozen=True)
class ContactSpec:
    type: str
    params: Any  # the slave type's parameter dataclass
    soil: SoilParameters | None = None  # None: the terrain's soil


@dataclass(frozen=True)
class WheelEntry:
    wheel_id: str
    mount_position_m: tuple[float, float, float]
    geometry: dict  # radius_m, width_m, mass_kg, grouser_count, grouser_height_m
    drive: dict
    contact: ContactSpec


@dataclass(frozen=True)
class Scenario:
    name: str
    simulation: SimulationSettings
    gravity_m_per_s2: float
    terrain: TerrainSpec
    rover: dict  # chassis and start values, keys as in master.RoverParameters
    wheels: tuple[WheelEntry, ...]
    output_dir: str
    terrain_snapshot_every_s: float = 0.0  # 0: snapshots at the start and the end only
    source: dict = field(default_factory=dict, compare=False)
    warnings: tuple[str, ...] = ()  # plausible but suspect input, "<key path>: <message>" (cosim_app.plausibility)
    checks: dict = field(default_factory=dict)  # run-time check name -> stop|warn|off (cosim_app.plausibility.CHECKS)


_WHEEL_GEOMETRY = {"radius_m": 0.125, "width_m": 0.125, "mass_kg": 2.0, "grouser_count": 12,
                   "grouser_height_m": 0.010}
_DRIVE_DEFAULTS = {"mode": "velocity", "angular_velocity_rad_per_s": 1.0, "torque_limit_Nm": 30.0,
                   "servo_gain_Nm_s_per_rad": 200.0, "torque_Nm": 0.0}
_ROVER_DEFAULTS = {"chassis_mass_kg": 46.0, "start_x_m": 0.5, "start_y_m": 0.0, "clearance_m": 0.0,
                   "initial_speed_m_per_s": 0.0}
DRIVE_MODES = ("velocity", "torque", "free")


def _read_simulation(s: _Section) -> SimulationSettings:
    sim = read_dataclass(s, SimulationSettings)
    if sim.integrator not in ("generalized_alpha", "trapezoidal"):
        raise ConfigError(s.key_path("integrator"), f"unknown value {sim.integrator!r}; expected generalized_alpha or trapezoidal")
    if sim.master_substeps < 1 or sim.record_every_steps < 1:
        bad = "master_substeps" if sim.master_substeps < 1 else "record_every_steps"
        raise ConfigError(s.key_path(bad), "must be >= 1")
    if sim.end_time_s <= sim.t0_s:
        raise ConfigError(s.key_path("end_time_s"), f"must be greater than t0_s={sim.t0_s:g}")
    ratio = (sim.end_time_s - sim.t0_s) / sim.communication_step_s
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
        raise ConfigError(s.key_path("end_time_s"), f"must be a whole number of communication steps "
                                                     f"({sim.communication_step_s:g} s), got {ratio:.6g} steps")
    return sim


def _read_gravity(top: _Section) -> float:
    if top.has("gravity") and top.has("gravity_m_per_s2"):
        raise ConfigError("gravity", "give either gravity (earth, moon, mars) or gravity_m_per_s2, not both")
    if top.has("gravity_m_per_s2"):
        return top.number("gravity_m_per_s2")
    return GRAVITY_PRESETS_M_PER_S2[top.string("gravity", "earth", choices=tuple(GRAVITY_PRESETS_M_PER_S2))]


def _read_range(s: _Section, key) -> tuple[float, float]:
    value = s.raw(key)
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ConfigError(s.key_path(key), f"expected [min, max] in m, got {value!r}")
    pair = tuple(check_number(v, f"{s.key_path(key)}[{i}]", "height_m") for i, v in enumerate(value))
    if pair[1] <= pair[0]:
        raise ConfigError(s.key_path(key), f"max must exceed min, got {list(pair)}")
    return pair


def _read_terrain(s: _Section, base_dir: Path) -> TerrainSpec:
    kind = s.string("type", choices=TERRAIN_TYPES)
    soil = read_soil(s.section("soil"))
    spacing = s.number("spacing_m", 0.01)
    spec = dict(type=kind, spacing_m=spacing, soil=soil, height_m=s.number("height_m", 0.0))
    if kind == "height_map":
        path = s.string("file")
        resolved = (base_dir / path) if not Path(path).is_absolute() else Path(path)
        if not resolved.is_file():
            raise ConfigError(s.key_path("file"), f"height map file not found: {resolved}")
        origin = s.vector("origin_m", 2, (0.0, 0.0))
        spec.update(file=str(resolved), x_range_m=(origin[0], origin[0]), y_range_m=(origin[1], origin[1]))
    else:
        spec.update(x_range_m=_read_range(s, "x_range_m"), y_range_m=_read_range(s, "y_range_m"))
        for key in ("x_range_m", "y_range_m"):
            low, high = spec[key]
            if (high - low) / spacing > 20000:
                raise ConfigError(s.key_path(key), f"{(high - low) / spacing:.0f} nodes per axis at spacing_m={spacing:g}; at most 20000")
    if kind == "ramp":
        spec.update(ramp_start_x_m=s.number("ramp_start_x_m"), ramp_angle_deg=s.number("ramp_angle_deg"))
        if not -60 <= spec["ramp_angle_deg"] <= 60:
            raise ConfigError(s.key_path("ramp_angle_deg"), f"must be within [-60, 60] deg, got {spec['ramp_angle_deg']:g}")
    s.done()
    return TerrainSpec(**spec)


def _read_contact(s: _Section, slave_types: dict, base_dir: Path) -> ContactSpec:
    kind = s.string("type", choices=sorted(slave_types))
    params_cls = slave_types[kind][1]
    soil = read_soil(s.section("soil")) if s.has("soil") else None
    if params_cls is None:
        s.done()
        return ContactSpec(kind, None, soil)
    if hasattr(params_cls, "from_config"):  # structured parameters (FMU variable mappings)
        return ContactSpec(kind, params_cls.from_config(s, base_dir), soil)
    return ContactSpec(kind, read_dataclass(s, params_cls), soil)


def _read_geometry(s: _Section, base: dict) -> dict:
    geometry = dict(base)
    for key, default in base.items():
        if s.has(key):
            geometry[key] = s.integer(key) if isinstance(default, int) else s.number(key)
    return geometry


def _read_drive(s: _Section, base: dict) -> dict:
    drive = dict(base)
    if s.has("mode"):
        drive["mode"] = s.string("mode", choices=DRIVE_MODES)
    for key in base:
        if key != "mode" and s.has(key):
            drive[key] = s.number(key)
    s.done()
    return drive


def _merge_contact(defaults: dict | None, own: dict | None) -> dict | None:
    if own is None:
        return defaults
    if defaults is None or not isinstance(own, dict) or not isinstance(defaults, dict):
        return own
    if "type" in own and own.get("type") != defaults.get("type"):
        return own  # another tier: the defaults' parameters belong to the other type
    return {**defaults, **own}


def _read_rover(s: _Section, slave_types: dict, base_dir: Path):
    rover = dict(_ROVER_DEFAULTS)
    for key in _ROVER_DEFAULTS:
        if s.has(key):
            rover[key] = s.number(key)
    rover["chassis_size_m"] = s.vector("chassis_size_m", 3, (0.6, 0.3, 0.1))
    for i, v in enumerate(rover["chassis_size_m"]):
        if v <= 0:
            raise ConfigError(f"{s.key_path('chassis_size_m')}[{i}]", f"must be > 0, got {v:g}")
    rover["fixed_chassis"] = s.boolean("fixed_chassis", False)
    rover["planar"] = s.boolean("planar", False)
    defaults = s.section("wheel_defaults")
    geometry = _read_geometry(defaults, _WHEEL_GEOMETRY)
    drive = _read_drive(defaults.section("drive"), _DRIVE_DEFAULTS)
    default_contact = defaults.raw("contact", None)
    if default_contact is not None:  # checked where it is written, not only under each wheel using it
        _read_contact(_Section(default_contact, defaults.key_path("contact")), slave_types, base_dir)
    defaults.done()
    wheels, seen = [], {}
    for w in s.sections("wheels"):
        wheel_id = w.string("id")
        if not wheel_id or not wheel_id.replace("_", "").isalnum():
            raise ConfigError(w.key_path("id"), f"wheel ids are letters, digits and _, got {wheel_id!r}")
        if wheel_id in seen:
            raise ConfigError(w.key_path("id"), f"duplicate wheel id {wheel_id!r} (also {seen[wheel_id]})")
        seen[wheel_id] = w.path
        contact_data = _merge_contact(default_contact, w.raw("contact", None))
        if contact_data is None:
            raise ConfigError(w.key_path("contact"), "missing required field (or set rover.wheel_defaults.contact)")
        wheels.append(WheelEntry(
            wheel_id=wheel_id, mount_position_m=w.vector("mount_position_m", 3),
            geometry=_read_geometry(w, geometry), drive=_read_drive(w.section("drive"), drive),
            contact=_read_contact(_Section(contact_data, w.key_path("contact")), slave_types, base_dir)))
        w.done()
    s.done()
    return rover, tuple(wheels)


def _read_output(output: _Section, sim: SimulationSettings, name: str) -> tuple[str, float]:
    """``output.dir`` (default results/<name>) and ``output.terrain_snapshot_every_s`` (0: none)."""
    output_dir = output.string("dir", f"results/{name}")
    snapshot_every = output.number("terrain_snapshot_every_s", 0.0)
    if snapshot_every > 0:
        steps = snapshot_every / sim.communication_step_s
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ConfigError(output.key_path("terrain_snapshot_every_s"),
                              f"must be a whole number of communication steps ({sim.communication_step_s:g} s)")
    output.done()
    return output_dir, snapshot_every


def parse_scenario(data, slave_types: dict, base_dir: Path = Path("."), name: str = "scenario") -> Scenario:
    """Check a scenario mapping; ``slave_types`` maps contact type names to (slave class, params class)."""
    top = _Section(data, "")
    sim = _read_simulation(top.section("simulation"))
    gravity = _read_gravity(top)
    terrain = _read_terrain(top.section("terrain", required=True), base_dir)
    rover, wheels = _read_rover(top.section("rover", required=True), slave_types, base_dir)
    output_dir, snapshot_every = _read_output(top.section("output"), sim, name)
    checks = read_checks(top.section("checks"))
    scenario_name = top.string("name", name)
    top.string("description", "")
    top.done()
    scenario = Scenario(scenario_name, sim, gravity, terrain, rover, wheels, output_dir, snapshot_every, source=data,
                        checks=checks)
    return dataclasses.replace(scenario, warnings=check_scenario(scenario))


class _UniqueKeySafeLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses a key given twice in one mapping (safe_load keeps the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


# YAML 1.1 (PyYAML) reads 2.0e5 or 1e-3 as strings: it wants a dot and a signed exponent. Read them as
# numbers, as every engineer writes them.
_UniqueKeySafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def load_scenario(path, slave_types: dict) -> Scenario:
    path = Path(path)
    return parse_scenario(load_yaml(path), slave_types, path.parent, path.stem)


def load_yaml(path, what: str = "scenario"):
    """The file's YAML data (safe loader, duplicate keys refused); unreadable files are a ConfigError."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError("", f"{what} file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError("", f"not valid YAML: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeySafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]  # ReaderError: no problem, 2 lines
        raise ConfigError("", f"not valid YAML{where}: {problem}") from None
    return data
