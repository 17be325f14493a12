"""The FMU slave adapter: any FMI 2.0 / 3.0 co-simulation FMU behind the pose -> wrench contract.

fmpy is the FMI layer; this module maps the contract onto the FMU's variables as YAML says:

* ``inputs`` (set before every ``doStep``): ``position`` (3 names, world, m), ``rotation`` (9 names,
  row-major; ``form: world_to_body`` is Modelica's ``frame_a.R.T``, ``body_to_world`` its transpose),
  ``velocity`` (3, m/s) and ``angular_velocity`` (3, rad/s), each ``frame: world`` or ``wheel``
  (resolved in the wheel body frame, as Modelica's ``frame_a.R.w``); optional extras the orchestrator
  offers: ``terrain_point`` (3, m) and ``terrain_normal`` (3) of the contact plane under the wheel and
  ``terrain_height`` (1, m, the surface below the centre), read from StepInput.plane: mapping any of them
  makes the adapter declare SlaveInfo terrain "plane", so the slave proxy serves it the same plane
  (cosim.terrain.contact_plane) as the native single-point tiers; and ``soil`` (contract soil field -> variable name: an input, set every step,
  or a parameter, set before initialisation; converted to the variable's declared unit, e.g. the friction
  angle to rad).
* ``outputs`` (read after ``doStep``): ``force`` (3, N) and ``torque`` (3, N m, about the wheel centre),
  each with ``frame: world | wheel`` and ``sign: on_wheel | cut`` (``cut``: a Modelica cut force at
  frame_a, what the wheel exerts on the FMU, i.e. minus the force on the wheel).
* ``diagnostics``: contract diagnostic name -> FMU output (e.g. ``sinkage_m: sinkage``; the unit follows
  from the name's suffix) and ``record``: further FMU outputs recorded as ``fmu.<name>``; Boolean outputs
  are recorded as 0/1. StepResult.diagnostics holds them as one float array in that order (the
  adapter's SlaveInfo.diagnostics: the mapped diagnostics, then the recorded outputs).
* ``parameters`` and ``start_values``: name -> value, set before initialisation.

Time semantics: inputs are the state at t_n; after ``doStep(t_n, h)`` the outputs are held over
[t_n, t_n+1). Model Exchange FMUs are rejected (by choice: a contact model's stiff dynamics belong to its
own solver; export it as co-simulation). Units declared in the modelDescription are checked against
the contract's; each FMU variable fills one contract slot; array variables are refused. Errors name the
FMU, the call or variable, the simulation time and the FMU's own last error message; the FMU's log goes
to the ``cosim.fmu`` logger (the run's ``run.log``) at the level of its status, under its wheel.

Step cost (issue 11): everything is laid out at set-up; a step writes the inputs in place into a ctypes
buffer (one compiled copy, plus ``vector.dot(rotation)`` for wheel-frame vectors), calls the FMU's C
functions directly (fmpy's status check, no per-call conversion), rotates the outputs by
``rotation.dot`` and finishes them in one compiled call into the one StepResult the slave returns every
step (valid until its next do_step). Rotations use the same BLAS calls as ``@``, so results are bit for
bit those of the plain formulas. ``benchmarks/bench_fmu.py`` times it against fmpy's own calls.
"""
from __future__ import annotations

import functools
import itertools
import logging
import math
import os
import shutil
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from .contract import (CONTACT_PLANE, DIMENSIONLESS, NO_TERRAIN, PLANE_SIZE, TORQUE_UNITS, Diagnostic, SlaveInfo,
                       StepResult, Wrench, units_from_name)
from .errors import ConfigError, SimulationError
from ._jit import njit
from .slave import ContactSlave

LOG = logging.getLogger("cosim.fmu")

# expected unit per contract quantity (the first spelling is the one error messages name)
_UNITS = {"position": ("m",), "rotation": DIMENSIONLESS, "velocity": ("m/s",), "angular_velocity": ("rad/s", "1/s"),
          "terrain_point": ("m",), "terrain_normal": DIMENSIONLESS, "terrain_height": ("m",),
          "force": ("N",), "torque": TORQUE_UNITS}
_SIZES = {"position": 3, "rotation": 9, "velocity": 3, "angular_velocity": 3, "terrain_point": 3,
          "terrain_normal": 3, "terrain_height": 1, "force": 3, "torque": 3}
# soil field -> {FMU unit: factor from the contract's value}; None: any unit (the Bekker moduli's depends on n)
_SOIL_UNITS = {"k_c_N_per_m_n1": None, "k_phi_N_per_m_n2": None, "n": {"1": 1.0, "": 1.0},
               "cohesion_Pa": {"Pa": 1.0, "N/m2": 1.0, "kPa": 1e-3},
               "friction_angle_deg": {"deg": 1.0, "rad": math.pi / 180.0},
               "shear_modulus_K_m": {"m": 1.0, "mm": 1e3}, "density_kg_per_m3": {"kg/m3": 1.0}}
_FRAME_CHOICES = {"position": ("world",), "velocity": ("world", "wheel"), "angular_velocity": ("world", "wheel"),
                  "force": ("world", "wheel"), "torque": ("world", "wheel")}
_REAL, _REAL_OR_BOOLEAN = ("Real", "Float64"), ("Real", "Float64", "Boolean")
_SETTABLE = ("parameter", "input")


@dataclass(frozen=True)
class Mapping:
    quantity: str
    variables: tuple[str, ...]
    frame: str = "world"
    option: str = ""  # rotation: form; force/torque: sign


@dataclass(frozen=True)
class SoilMapping:
    """A soil field fed to an FMU input (every step) or parameter (before initialisation)."""

    field: str
    variable: str
    factor: float  # FMU value = factor * contract value (its declared unit)
    causality: str


@dataclass(frozen=True)
class FmuConfig:
    """A checked FMU slave configuration (from YAML ``contact: {type: fmu, ...}``)."""

    path: str
    inputs: tuple[Mapping, ...]
    outputs: tuple[Mapping, ...]
    soil: tuple[SoilMapping, ...] = ()
    parameters: tuple[tuple[str, float], ...] = ()
    diagnostics: tuple[tuple[str, str], ...] = ()
    record: tuple[str, ...] = ()
    booleans: frozenset[str] = frozenset()  # the Boolean outputs among diagnostics and record (read as 0/1)

    @classmethod
    def from_config(cls, section, base_dir: Path) -> "FmuConfig":
        return read_fmu_config(section, base_dir)


@contextmanager
def working_directory_kept():
    """fmpy changes into the FMU's binary folder to load it and stays there when loading fails."""
    cwd = os.getcwd()
    try:
        yield
    finally:
        os.chdir(cwd)


def _under_build_folder(path: Path) -> bool:
    parent = path.resolve().parent
    return parent.name == "build" and parent.parent.name == "fmus"


def _fmi_version(path: Path, where: str) -> str:
    try:
        with zipfile.ZipFile(path) as archive:
            root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    except (KeyError, ElementTree.ParseError, zipfile.BadZipFile) as exc:
        raise ConfigError(where, f"{path.name}: cannot read modelDescription.xml: {exc}") from None
    return root.get("fmiVersion", "")


def read_description(path: Path, where: str = ""):
    """The checked modelDescription of an FMU file (fmpy's), or a ConfigError at ``where``."""
    from fmpy.model_description import read_model_description

    path = Path(path)
    if not path.is_file():
        hint = "; build it with `cosim build-fmus`" if _under_build_folder(path) else ""
        raise ConfigError(where, f"FMU file not found: {path}{hint}")
    if not zipfile.is_zipfile(path):
        raise ConfigError(where, f"{path.name} is not an FMU (not a zip archive)")
    version = _fmi_version(path, where)
    if version != "2.0" and not version.startswith("3."):
        raise ConfigError(where, f"{path.name}: FMI {version or '(no fmiVersion)'} is not supported "
                                 f"(FMI 2.0 or 3.0 co-simulation)")
    try:
        return read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises several kinds for a broken modelDescription
        raise ConfigError(where, f"{path.name}: cannot read modelDescription.xml: {exc}") from None


def _names(section, key, size):
    value = section.raw(key)
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or len(value) != size or not all(isinstance(v, str) for v in value):
        raise ConfigError(section.key_path(key), f"expected {size} FMU variable name(s), got {value!r}")
    return tuple(value)


def _read_mapping(parent, quantity):
    raw = parent.raw(quantity)
    size = _SIZES[quantity]
    if isinstance(raw, dict):
        s = parent.section(quantity)
        names = _names(s, "variables", size)
        frame = s.string("frame", "world", choices=_FRAME_CHOICES.get(quantity, ("world",)))
        option = ""
        if quantity == "rotation":
            option = s.string("form", "world_to_body", choices=("world_to_body", "body_to_world"))
        elif quantity in ("force", "torque"):
            option = s.string("sign", "on_wheel", choices=("on_wheel", "cut"))
        s.done()
        return Mapping(quantity, names, frame, option)
    names = _names(parent, quantity, size)
    default_option = {"rotation": "world_to_body", "force": "on_wheel", "torque": "on_wheel"}.get(quantity, "")
    return Mapping(quantity, names, "world", default_option)


class _Variables:
    """The FMU's variables, checked as they are mapped; each may fill one contract slot only."""

    def __init__(self, fmu_name: str, description):
        self.fmu_name = fmu_name
        self.by_name = {v.name: v for v in description.modelVariables}
        self.slots: dict[str, str] = {}

    def claim(self, name, where, causalities=None, units=None, types=_REAL, slot=""):
        """The variable ``name`` for the slot at YAML key ``where`` (``slot`` names it in unit errors),
        after checking that it fits; ``causalities``/``units`` None: any."""
        variable = self.by_name.get(name)
        if variable is None:
            raise ConfigError(where, f"FMU {self.fmu_name} has no variable {name!r}")
        if name in self.slots:
            raise ConfigError(where, f"{name!r} of {self.fmu_name} is already mapped at {self.slots[name]}; "
                                     f"an FMU variable can fill one contract slot only")
        if causalities is not None and variable.causality not in causalities:
            raise ConfigError(where, f"{name!r} of {self.fmu_name} has causality {variable.causality!r}; "
                                     f"expected {' or '.join(repr(c) for c in causalities)}")
        if getattr(variable, "dimensions", None):
            raise ConfigError(where, f"{name!r} of {self.fmu_name} is an array ({len(variable.dimensions)} "
                                     f"dimension(s)); map its scalar elements, or a scalar variable")
        if variable.type not in types:
            raise ConfigError(where, f"{name!r} of {self.fmu_name} is {variable.type}; expected "
                                     f"{'/'.join(types)}")
        unit = self.unit(variable)
        if variable.type != "Boolean" and unit is not None and units is not None and unit not in units:
            raise ConfigError(where, f"{name!r} of {self.fmu_name} has unit {unit!r}; {slot} is in "
                                     f"{' or '.join(repr(u) for u in units if u)}")
        self.slots[name] = where
        return variable

    @staticmethod
    def unit(variable):
        declared = getattr(variable, "declaredType", None)
        return variable.unit if variable.unit is not None else getattr(declared, "unit", None)

    def claim_mapping(self, mapping: Mapping, where: str, causality: str):
        for i, name in enumerate(mapping.variables):
            self.claim(name, f"{where}[{i}]" if len(mapping.variables) > 1 else where, (causality,),
                       _UNITS[mapping.quantity], slot=f"the contract's {mapping.quantity}")


def read_fmu_config(section, base_dir: Path) -> FmuConfig:
    raw_path = section.string("path")
    path = Path(raw_path) if Path(raw_path).is_absolute() else Path(base_dir) / raw_path
    where = section.key_path("path")
    description = read_description(path, where)
    if description.coSimulation is None:
        kinds = "Model Exchange" if description.modelExchange is not None else "no interface"
        raise ConfigError(where, f"{path.name} offers {kinds} only; co-simulation is required (Model Exchange "
                                 f"FMUs are not supported: export the contact model as a co-simulation FMU)")
    _check_binary(path, description, where)
    variables = _Variables(path.name, description)
    inputs, soil = _read_inputs(section.section("inputs", required=True), variables)
    outputs = _read_outputs(section.section("outputs", required=True), variables)
    parameters = _read_parameters(section, variables)
    diagnostics, record, booleans = _read_diagnostics(section, variables)
    section.done()
    return FmuConfig(str(path), inputs, outputs, soil, parameters, diagnostics, record, booleans)


def _read_inputs(inputs_section, variables):
    inputs = []
    for quantity in ("position", "rotation", "velocity", "angular_velocity", "terrain_point", "terrain_normal",
                     "terrain_height"):
        if inputs_section.has(quantity) or quantity in ("position", "rotation", "velocity", "angular_velocity"):
            mapping = _read_mapping(inputs_section, quantity)
            variables.claim_mapping(mapping, inputs_section.key_path(quantity), "input")
            inputs.append(mapping)
    soil = []
    if inputs_section.has("soil"):
        section = inputs_section.section("soil")
        for field in list(section.data):
            if field not in _SOIL_UNITS:
                raise ConfigError(section.key_path(field), f"unknown soil field; known: {', '.join(_SOIL_UNITS)}")
            soil.append(_read_soil(section, field, variables))
        section.done()
    inputs_section.done()
    return tuple(inputs), tuple(soil)


def _read_soil(section, field, variables):
    """A soil field to an FMU input or parameter, converted to the variable's declared unit."""
    name, where, factors = section.string(field), section.key_path(field), _SOIL_UNITS[field]
    variable = variables.claim(name, where, _SETTABLE, None if factors is None else tuple(factors),
                               slot=f"soil field {field!r} (converted)")
    if variable.variability == "constant":
        raise ConfigError(where, f"{name!r} of {variables.fmu_name} is a constant: it cannot be set")
    unit = variables.unit(variable)
    factor = 1.0 if factors is None or unit is None else factors[unit]
    return SoilMapping(field, name, factor, variable.causality)


def _read_outputs(outputs_section, variables):
    outputs = []
    for quantity in ("force", "torque"):
        mapping = _read_mapping(outputs_section, quantity)
        variables.claim_mapping(mapping, outputs_section.key_path(quantity), "output")
        outputs.append(mapping)
    outputs_section.done()
    return tuple(outputs)


def _read_parameters(section, variables):
    parameters = []
    for key in ("parameters", "start_values"):
        values = section.section(key)
        for name in list(values.data):
            value, where = values.raw(name), values.key_path(name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(where, f"expected a number, got {value!r}")
            variable = variables.by_name.get(name)
            if variable is not None and (variable.causality == "output" or variable.variability == "constant"):
                raise ConfigError(where, f"{name!r} of {variables.fmu_name} is {variable.causality} "
                                         f"{variable.variability}: it cannot be set")
            variables.claim(name, where)
            parameters.append((name, float(value)))
        values.done()
    return tuple(parameters)


def _read_diagnostics(section, variables):
    """Contract diagnostics (unit from the name's suffix) and further recorded outputs; Booleans as 0/1."""
    diagnostics, booleans = [], set()
    diag = section.section("diagnostics")
    for key in list(diag.data):
        name, units = diag.string(key), units_from_name(key)
        variable = variables.claim(name, diag.key_path(key), ("output",), units, _REAL_OR_BOOLEAN,
                                   slot=f"diagnostic {key!r}")
        if variable.type == "Boolean":
            if units != DIMENSIONLESS:
                raise ConfigError(diag.key_path(key), f"{name!r} of {variables.fmu_name} is a Boolean; "
                                                      f"{key!r} is in {units[0]!r}")
            booleans.add(name)
        diagnostics.append((key, name))
    diag.done()
    record = section.raw("record", [])
    if not isinstance(record, list) or not all(isinstance(r, str) for r in record):
        raise ConfigError(section.key_path("record"), f"expected a list of FMU output names, got {record!r}")
    for i, name in enumerate(record):
        variable = variables.claim(name, f"{section.key_path('record')}[{i}]", ("output",), None, _REAL_OR_BOOLEAN)
        if variable.type == "Boolean":
            booleans.add(name)
    return tuple(diagnostics), tuple(record), frozenset(booleans)


def _check_binary(path: Path, description, where):
    from fmpy import platform, platform_tuple, sharedLibraryExtension

    identifier = description.coSimulation.modelIdentifier
    folder = platform if description.fmiVersion.startswith("2") else platform_tuple
    wanted = f"binaries/{folder}/{identifier}{sharedLibraryExtension}"
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    if wanted not in names:
        present = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
        raise ConfigError(where, f"{path.name} has no binary for this platform ({wanted}); it has: "
                                 f"{', '.join(present) or 'no binaries'}")


# -- the slave -------------------------------------------------------------------------------------
# fmpy keeps one FMI 2.0 logger per process (its native proxy formats the variadic message), so every
# instance gets the same callback and its componentEnvironment (a key in this table) names the instance.
_INSTANCES: dict[int, "FmuSlave"] = {}
_INSTANCE_KEYS = itertools.count(1)
_LOG_LEVELS = {0: logging.INFO, 1: logging.WARNING, 2: logging.ERROR, 3: logging.ERROR, 4: logging.ERROR}
_DISCARD = 2  # FMI status from which on a message explains a failure
_WARNING = 1  # the worst status a call may return and still have succeeded (fmpy raises above it)


def _route_fmi2_message(environment, instance_name, status, category, message):
    slave = _INSTANCES.get(environment)
    if slave is not None:
        slave.log_message(status, category, message)
    else:
        LOG.log(_LOG_LEVELS.get(status, logging.INFO), "FMU instance %s: %s", _text(instance_name), _text(message))


@functools.cache
def _fmi2_logger():
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    return fmi2CallbackLoggerTYPE(_route_fmi2_message)  # cached: it must outlive every instance using it


def _text(value) -> str:
    return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)


def fmu_slave_info(config: FmuConfig) -> SlaveInfo:
    """An FMU's declaration: the contact plane if a terrain input is mapped, and its diagnostics (units from the names' suffixes; further recorded outputs ``fmu.NAME`` as they come)."""
    terrain_inputs = {m.quantity for m in config.inputs} & {"terrain_point", "terrain_normal", "terrain_height"}
    diagnostics = tuple(Diagnostic(key, units_from_name(key)[0], f"FMU output {name}") for key, name in config.diagnostics)
    recorded = tuple(Diagnostic(f"fmu.{r}", units_from_name(f"fmu.{r}")[0], f"FMU output {r}") for r in config.record)
    return SlaveInfo(terrain=CONTACT_PLANE if terrain_inputs else NO_TERRAIN,
                     diagnostics=diagnostics + recorded)


class FmuSlave(ContactSlave):
    """Runs one FMU instance per wheel."""

    Parameters = FmuConfig

    def __init__(self, config: FmuConfig):
        self.config = config
        self.name = Path(config.path).name
        self.info = fmu_slave_info(config)
        self.fmu = None
        self.unzipped = None
        self.time_s = 0.0
        self.key = next(_INSTANCE_KEYS)
        self.failure_reason = None  # the FMU's last error message
        self.initialised = False  # only an initialised instance that never failed may be terminated

    # -- lifecycle ---------------------------------------------------------------------------------
    def setup(self, wheel, soil):
        from fmpy import extract
        from fmpy.model_description import read_model_description

        super().setup(wheel, soil)
        description = read_model_description(self.config.path, validate=False)
        self.description = description
        self.fmi2 = description.fmiVersion.startswith("2")
        _INSTANCES[self.key] = self
        with working_directory_kept():
            self.unzipped = extract(self.config.path)
        common = dict(guid=description.guid, unzipDirectory=self.unzipped,
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName=f"{wheel.wheel_id}")
        self.phase = "loading its binary"
        try:
            with working_directory_kept():
                if self.fmi2:
                    self._instantiate_fmi2(common)
                else:
                    self._instantiate_fmi3(common)
        except Exception as exc:
            self._release()
            raise SimulationError(f"FMU {self.name} of wheel {wheel.wheel_id!r}: {self.phase} failed: "
                                  f"{self.failure_reason or exc}") from None
        self._bind(description, soil)

    def _bind(self, description, soil):
        refs = {v.name: v.valueReference for v in description.modelVariables}
        config, booleans = self.config, self.config.booleans
        self.outputs = {m.quantity: m for m in config.outputs}
        soil_value = {s: s.factor * float(getattr(soil, s.field)) for s in config.soil}
        soil_inputs = [s for s in config.soil if s.causality == "input"]  # set every step with the pose
        soil_parameters = [s for s in config.soil if s.causality == "parameter"]  # set before initialisation
        input_refs = [refs[n] for m in config.inputs for n in m.variables] + [refs[s.variable] for s in soil_inputs]
        self.parameter_refs = [refs[n] for n, _ in config.parameters] + [refs[s.variable] for s in soil_parameters]
        self.parameter_values = [v for _, v in config.parameters] + [soil_value[s] for s in soil_parameters]
        diagnostic_outputs = [n for _, n in config.diagnostics] + list(config.record)
        reals = [n for m in config.outputs for n in m.variables] + [n for n in diagnostic_outputs if n not in booleans]
        bools = [n for n in diagnostic_outputs if n in booleans]
        self.output_names = reals + bools
        self._bind_calls(input_refs, [refs[n] for n in reals], [refs[n] for n in bools])
        inputs = self._inputs = np.ctypeslib.as_array(self._in_values)
        self._plan, self._rotated_inputs = _input_plan(config.inputs, inputs)
        self._no_plane = np.zeros(PLANE_SIZE)  # what write_inputs reads when no terrain input is mapped
        inputs[len(inputs) - len(soil_inputs):] = [soil_value[s] for s in soil_inputs]  # constant: written once
        self._bind_outputs(diagnostic_outputs, reals, bools)

    def _bind_outputs(self, diagnostic_outputs, reals, bools):
        """The StepResult every step returns and how the FMU's output buffer becomes it: the wrench, then the
        diagnostics in their declared order (a view of the buffer, the Booleans written after the reals, when
        they come last; else gathered into an array of their own)."""
        n_real = len(reals)
        outputs = np.ctypeslib.as_array(self._out_values)
        self._real_outputs = outputs[:n_real]
        self._wrench = np.zeros(6)
        self._rotated_outputs, self._wrench_plan = _wrench_plan((self.outputs["force"], self.outputs["torque"]),
                                                                outputs, self._wrench)
        booleans = np.ctypeslib.as_array(self._bool_values) if bools else np.zeros(0, dtype=np.int32)
        self._gather = None
        if diagnostic_outputs[len(diagnostic_outputs) - len(bools):] == bools:
            diagnostics = outputs[6:]
            self._booleans, self._boolean_target = booleans, outputs[n_real:]
        else:
            position = {n: i for i, n in enumerate(diagnostic_outputs)}
            diagnostics = np.zeros(len(diagnostic_outputs))
            self._gather = _diagnostics_gather(diagnostics, [position[n] for n in reals[6:]], outputs[6:n_real],
                                               [position[n] for n in bools], booleans)
            self._booleans, self._boolean_target = booleans[:0], outputs[:0]
        self._result = StepResult(Wrench(self._wrench[0:3], self._wrench[3:6]), diagnostics)

    def _instantiate_fmi2(self, common):
        from ctypes import byref

        from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions
        from fmpy.logging import addLoggerProxy

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _fmi2_logger()
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        callbacks.componentEnvironment = self.key
        addLoggerProxy(byref(callbacks))
        self._callbacks = callbacks  # kept alive while the FMU may call it
        self.fmu = FMU2Slave(**common)
        self.phase = "fmi2Instantiate"
        self.fmu.instantiate(callbacks=callbacks, loggingOn=LOG.isEnabledFor(logging.DEBUG))
        self._set = self.fmu.setReal  # set-up only (parameters)
        self._call_names = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "fmi2GetBoolean")

    def _instantiate_fmi3(self, common):
        from fmpy.fmi3 import FMU3Slave

        self.fmu = FMU3Slave(**common)
        self.phase = "fmi3InstantiateCoSimulation"
        # fmpy makes one FMI 3.0 callback per instance (no proxy): a bound method names this instance
        self.fmu.instantiate(logMessage=self._log_fmi3, loggingOn=LOG.isEnabledFor(logging.DEBUG))
        self._set = self.fmu.setFloat64  # set-up only (parameters)
        self._call_names = ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64", "fmi3GetBoolean")

    def _bind_calls(self, input_refs, real_refs, boolean_refs):
        """The per-step exchange: the FMU's C functions called directly on preallocated ctypes buffers.
        fmpy's setReal/getReal build new arrays on every call and its fmi2*/fmi3* wrappers add a Python
        call each: together several times the FMU's own step."""
        from ctypes import c_double, c_uint32

        from fmpy.fmi2 import fmi2Boolean
        from fmpy.fmi3 import fmi3Boolean

        n_in, n_out, n_bool = len(input_refs), len(real_refs), len(boolean_refs)
        # the FMU writes the reals at the start; Booleans are appended as 0/1 where they come last
        self._in_values, self._out_values = (c_double * n_in)(), (c_double * (n_out + n_bool))()
        self._bool_values = ((fmi2Boolean if self.fmi2 else fmi3Boolean) * n_bool)()
        buffers = ((c_uint32 * n_in)(*input_refs), self._in_values, (c_uint32 * n_out)(*real_refs),
                   self._out_values, (c_uint32 * n_bool)(*boolean_refs), self._bool_values)
        self._exchange = _fmi2_exchange(self.fmu, *buffers) if self.fmi2 else _fmi3_exchange(self.fmu, self.name,
                                                                                              *buffers)

    def _log_fmi3(self, environment, status, category, message):
        self.log_message(status, category, message)

    def log_message(self, status, category, message):
        """An FMU log message into the run's log, at the level of its status, under this wheel."""
        text = _text(message)
        if status >= _DISCARD:
            self.failure_reason = text
        LOG.log(_LOG_LEVELS.get(status, logging.INFO), "FMU %s (wheel %s) [%s] t=%.6g s: %s", self.name,
                self.wheel.wheel_id, _text(category), self.time_s, text)

    def start(self, t0_s):
        self.time_s = t0_s
        try:
            if self.parameter_refs:
                self.phase = self._call_names[0]
                self._set(self.parameter_refs, self.parameter_values)
            if self.fmi2:
                self.phase = "fmi2SetupExperiment"
                self.fmu.setupExperiment(startTime=t0_s)
                self.phase = "fmi2EnterInitializationMode"
                self.fmu.enterInitializationMode()
                self.phase = "fmi2ExitInitializationMode"
                self.fmu.exitInitializationMode()
            else:
                self.phase = "fmi3EnterInitializationMode"
                self.fmu.enterInitializationMode(startTime=t0_s)
                self.phase = "fmi3ExitInitializationMode"
                self.fmu.exitInitializationMode()
        except Exception as exc:
            raise SimulationError(f"FMU {self.name} of wheel {self.wheel.wheel_id!r}: initialisation failed in "
                                  f"{self.phase} at t={t0_s:.6g} s: {self.failure_reason or exc}") from None
        self.initialised = True

    def end(self):
        if self.fmu is not None and self.initialised:
            try:
                self.fmu.terminate()
            except Exception as exc:  # freeing it is all that is left to do
                LOG.warning("FMU %s (wheel %s): terminate failed: %s", self.name, self.wheel.wheel_id, exc)
        self._release()

    def _release(self):
        if self.fmu is not None:
            try:
                with working_directory_kept():
                    if self.fmu.component:
                        self.fmu.freeInstance()
                    else:  # instantiation failed: there is no instance, only the loaded library
                        self.fmu.freeLibrary()
            except Exception as exc:
                LOG.warning("FMU %s: freeing it failed: %s", self.name, exc)
            self.fmu = None
        self.initialised = False
        _INSTANCES.pop(self.key, None)
        if self.unzipped:  # only now: the instance may use its extracted files until freed
            shutil.rmtree(self.unzipped, ignore_errors=True)
            self.unzipped = None

    # -- stepping ----------------------------------------------------------------------------------
    def do_step(self, step):
        """Inputs written in place into the FMU's buffer, the exchange, outputs mapped in place into the one
        StepResult this slave returns every step (valid until its next do_step)."""
        t_s = self.time_s = step.t_s
        state, plane = step.state, step.plane
        try:
            write_inputs(self._inputs, self._plan, state.position_m, state.rotation, state.velocity_m_per_s,
                         state.angular_velocity_rad_per_s, self._no_plane if plane is None else plane.values)
            for vector, target in self._rotated_inputs:
                getattr(state, vector).dot(state.rotation, target)  # rotation.T @ vector bit for bit, faster
            self._exchange(t_s, step.step_s)
        except SimulationError:
            self.initialised = False
            raise
        except Exception as exc:
            self.initialised = False  # a failed instance may only be freed
            raise SimulationError(f"FMU {self.name} of wheel {self.wheel.wheel_id!r}: {self._failed_call(exc)} "
                                  f"failed at t={t_s:.6g} s: {self.failure_reason or exc}") from None
        rotation = state.rotation
        for source, target in self._rotated_outputs:
            rotation.dot(source, target)  # as rotation @ source, bit for bit (the same BLAS call), faster
        if not finish_outputs(self._real_outputs, self._wrench, self._wrench_plan, self._booleans,
                              self._boolean_target):
            bad = next(n for n, v in zip(self.output_names, self._real_outputs.tolist()) if not math.isfinite(v))
            raise SimulationError(f"FMU {self.name} of wheel {self.wheel.wheel_id!r}: output {bad!r} is not finite "
                                  f"after {self._call_names[1]} at t={t_s:.6g} s")
        if self._gather is not None:
            self._gather()
        return self._result

    def _failed_call(self, exc) -> str:
        """The FMI function a failed FMU call names; anything else failed while the inputs were set."""
        from fmpy.fmi1 import FMICallException

        return exc.function if isinstance(exc, FMICallException) else self._call_names[0]


def _c_function(fmu, name):
    """The FMU's C function ``name`` called without ctypes' per-argument conversion (fmpy's argtypes): every
    argument is then passed as a ctypes object of the exact C type, which saves about 1 us per call."""
    from ctypes import CFUNCTYPE, c_int, c_void_p, cast

    return CFUNCTYPE(c_int)(cast(getattr(fmu.dll, name), c_void_p).value)


def _c_sizes(*arrays):
    from ctypes import c_size_t

    return tuple(c_size_t(len(a)) for a in arrays)


def _fmi2_exchange(fmu, vr_in, in_values, vr_out, out_values, vr_bool, bool_values):
    """set inputs, doStep, get outputs (and Booleans), each status checked as fmpy checks it."""
    from ctypes import c_double, c_void_p

    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Boolean

    set_real, do_step, get_real, get_bool = (_c_function(fmu, f"fmi2{name}") for name in
                                             ("SetReal", "DoStep", "GetReal", "GetBoolean"))
    component, t, h, no_set_prior = c_void_p(fmu.component), c_double(), c_double(), fmi2Boolean(1)
    (n_in, n_out, n_bool), booleans = _c_sizes(vr_in, vr_out, vr_bool), len(vr_bool) > 0

    def exchange(t_s, step_s):
        t.value, h.value = t_s, step_s
        status = set_real(component, vr_in, n_in, in_values)
        if status > _WARNING:
            raise FMICallException("fmi2SetReal", status)
        status = do_step(component, t, h, no_set_prior)
        if status > _WARNING:
            raise FMICallException("fmi2DoStep", status)
        status = get_real(component, vr_out, n_out, out_values)
        if status > _WARNING:
            raise FMICallException("fmi2GetReal", status)
        if booleans:
            status = get_bool(component, vr_bool, n_bool, bool_values)
            if status > _WARNING:
                raise FMICallException("fmi2GetBoolean", status)
    return exchange


def _fmi3_exchange(fmu, name, vr_in, in_values, vr_out, out_values, vr_bool, bool_values):
    from ctypes import c_double, c_void_p, pointer

    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import fmi3Boolean, fmi3Float64

    set_float, do_step, get_float, get_bool = (_c_function(fmu, f"fmi3{name}") for name in
                                               ("SetFloat64", "DoStep", "GetFloat64", "GetBoolean"))
    component, t, h, no_set_prior = c_void_p(fmu.component), c_double(), c_double(), fmi3Boolean(True)
    (n_in, n_out, n_bool), booleans = _c_sizes(vr_in, vr_out, vr_bool), len(vr_bool) > 0
    event, terminate, early, last = pointer(fmi3Boolean()), pointer(fmi3Boolean()), pointer(fmi3Boolean()), \
        pointer(fmi3Float64())

    def exchange(t_s, step_s):
        t.value, h.value = t_s, step_s
        status = set_float(component, vr_in, n_in, in_values, n_in)
        if status > _WARNING:
            raise FMICallException("fmi3SetFloat64", status)
        status = do_step(component, t, h, no_set_prior, event, terminate, early, last)
        if status > _WARNING:
            raise FMICallException("fmi3DoStep", status)
        if terminate.contents.value:
            raise SimulationError(f"FMU {name}: fmi3DoStep asked to terminate at t={t_s:.6g} s")
        status = get_float(component, vr_out, n_out, out_values, n_out)
        if status > _WARNING:
            raise FMICallException("fmi3GetFloat64", status)
        if booleans:
            status = get_bool(component, vr_bool, n_bool, bool_values, n_bool)
            if status > _WARNING:
                raise FMICallException("fmi3GetBoolean", status)
    return exchange


# where an FMU input comes from: the state's arrays, then the contact plane's values (write_inputs' arguments)
_POSITION, _ROTATION, _VELOCITY, _ANGULAR_VELOCITY, _PLANE = range(5)
_SOURCES = {"position": _POSITION, "velocity": _VELOCITY, "angular_velocity": _ANGULAR_VELOCITY}
_VECTORS = {"velocity": "velocity_m_per_s", "angular_velocity": "angular_velocity_rad_per_s"}
_PLANE_START = {"terrain_point": 0, "terrain_normal": 3, "terrain_height": 6}  # in ContactPlane.values


def _input_plan(inputs, buffer):
    """How the mapped quantities fill the FMU's input buffer: rows (source, index in it, index in the buffer)
    for the values copied (rotation index row-major into the state's matrix), and (state vector, buffer
    slice) for the vectors resolved in the wheel frame (rotation.T @ vector, by BLAS as ever)."""
    rows, rotated, offset = [], [], 0
    for m in inputs:
        size = _SIZES[m.quantity]
        if m.quantity == "rotation":
            transposed = m.option == "world_to_body"
            rows += [(_ROTATION, 3 * (k % 3) + k // 3 if transposed else k, offset + k) for k in range(9)]
        elif m.quantity in _PLANE_START:
            rows += [(_PLANE, _PLANE_START[m.quantity] + k, offset + k) for k in range(size)]
        elif m.frame == "wheel":
            rotated.append((_VECTORS[m.quantity], buffer[offset:offset + size]))
        else:
            rows += [(_SOURCES[m.quantity], k, offset + k) for k in range(size)]
        offset += size
    return np.array(rows, dtype=np.int64).reshape(-1, 3), tuple(rotated)


@njit
def write_inputs(buffer, plan, position, rotation, velocity, angular_velocity, plane):
    """The copied FMU inputs, per row of ``plan`` (see _input_plan): one compiled call instead of a numpy
    copy per quantity."""
    for row in range(plan.shape[0]):
        source, i, j = plan[row, 0], plan[row, 1], plan[row, 2]
        if source == _POSITION:
            buffer[j] = position[i]
        elif source == _ROTATION:
            buffer[j] = rotation[i // 3, i % 3]
        elif source == _VELOCITY:
            buffer[j] = velocity[i]
        elif source == _ANGULAR_VELOCITY:
            buffer[j] = angular_velocity[i]
        else:
            buffer[j] = plane[i]


# how each wrench element is made from the FMU's outputs (finish_outputs), after the wheel-frame rotations
_ROTATED, _ROTATED_NEGATED, _COPIED, _COPIED_NEGATED = range(4)


def _wrench_plan(mappings, outputs, wrench):
    """The (FMU output slice, wrench slice) pairs rotated to the world frame, and per wrench element its
    _ROTATED.. code (its mapping's frame and sign: ``cut`` values are negated after the rotation)."""
    rotated, plan = [], []
    for k, mapping in enumerate(mappings):
        cut = mapping.option == "cut"
        if mapping.frame == "wheel":
            rotated.append((outputs[3 * k:3 * k + 3], wrench[3 * k:3 * k + 3]))
            plan += [_ROTATED_NEGATED if cut else _ROTATED] * 3
        else:
            plan += [_COPIED_NEGATED if cut else _COPIED] * 3
    return tuple(rotated), np.array(plan, dtype=np.int64)


@njit
def finish_outputs(reals, wrench, plan, booleans, boolean_target) -> bool:
    """The wrench's world-frame elements copied, its cut ones negated (by ``plan``), the Booleans written as
    0.0/1.0 (any non-zero is true); False if a real FMU output is not finite. One compiled call: numpy's
    negative and a casting comparison cost about 1 and 4 us each."""
    for j in range(6):
        code = plan[j]
        if code == _ROTATED_NEGATED:
            wrench[j] = -wrench[j]
        elif code == _COPIED:
            wrench[j] = reals[j]
        elif code == _COPIED_NEGATED:
            wrench[j] = -reals[j]
    for i in range(booleans.size):
        boolean_target[i] = 1.0 if booleans[i] != 0 else 0.0
    for value in reals:
        if not math.isfinite(value):
            return False
    return True


def _diagnostics_gather(diagnostics, real_positions, reals, boolean_positions, booleans):
    """Real and Boolean (as 0/1) FMU outputs into ``diagnostics`` at their declared positions."""
    real_positions, boolean_positions = np.array(real_positions, dtype=int), np.array(boolean_positions, dtype=int)

    def gather():
        diagnostics[real_positions] = reals
        diagnostics[boolean_positions] = booleans != 0
    return gather


# -- `cosim info FILE.fmu` ---------------------------------------------------------------------------
_VARIABLE_COLUMNS = ("name", "causality", "variability", "type", "unit", "start", "description")


def describe_fmu(path) -> str:
    """What an FMU offers: FMI version, model, GUID/instantiationToken, interfaces and a variable table."""
    from fmpy import supported_platforms

    path = Path(path)
    description = read_description(path)
    token = "instantiationToken" if description.fmiVersion.startswith("3") else "GUID"
    lines = [f"{path.name}: FMI {description.fmiVersion}, model {description.modelName}",
             f"  {token}: {description.guid}",
             f"  description: {description.description or '-'}",
             f"  generated by: {description.generationTool or '-'}",
             f"  co-simulation: {_capabilities(description.coSimulation)}",
             f"  model exchange: {_capabilities(description.modelExchange)}",
             f"  platforms: {', '.join(supported_platforms(str(path))) or '-'}",
             f"  variables ({len(description.modelVariables)}):"]
    rows = [_VARIABLE_COLUMNS] + [_variable_row(v) for v in description.modelVariables]
    widths = [max(len(row[i]) for row in rows) for i in range(len(_VARIABLE_COLUMNS) - 1)]
    for row in rows:
        lines.append("    " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)) + "  " + row[-1])
    return "\n".join(lines)


def _capabilities(interface) -> str:
    if interface is None:
        return "no"
    flags = [name for name in sorted(dir(interface))
             if name.startswith(("can", "provides", "has", "might", "needs")) and getattr(interface, name) is True]
    return f"modelIdentifier {interface.modelIdentifier}" + (f"; {', '.join(flags)}" if flags else "")


def _variable_row(variable) -> tuple[str, ...]:
    dimensions = getattr(variable, "dimensions", None)
    kind = variable.type + (f"[{len(dimensions)}-dim array]" if dimensions else "")
    unit = _Variables.unit(variable)
    return (variable.name, variable.causality or "-", variable.variability or "-", kind,
            unit if unit is not None else "-", "-" if variable.start is None else str(variable.start),
            variable.description or "")
