"""The FMU slave adapter: any FMI 2.0 / 3.0 co-simulation FMU behind the pose -> wrench contract.

fmpy is the FMI layer; this module maps the contract onto the FMU's variables as YAML says:

* ``inputs`` (set before every ``doStep``): ``position`` (3 names, world, m), ``rotation`` (9 names,
  row-major; ``form: world_to_body`` is Modelica's ``frame_a.R.T``, ``body_to_world`` its transpose),
  ``velocity`` (3, m/s) and ``angular_velocity`` (3, rad/s), each ``frame: world`` or ``wheel``
  (resolved in the wheel body frame, as Modelica's ``frame_a.R.w``); optional extras the orchestrator
  offers: ``terrain_point`` (3, m) and ``terrain_normal`` (3) of the contact plane under the wheel
  (the same plane the native single-point tiers use, cosim.terrain.wheel_contact), ``terrain_height``
  (1, m, below the centre) and ``soil`` (contract soil field -> variable name).
* ``outputs`` (read after ``doStep``): ``force`` (3, N) and ``torque`` (3, N m, about the wheel centre),
  each with ``frame: world | wheel`` and ``sign: on_wheel | cut`` (``cut``: a Modelica cut force at
  frame_a, what the wheel exerts on the FMU, i.e. minus the force on the wheel).
* ``diagnostics``: contract diagnostic name -> FMU output (e.g. ``sinkage_m: sinkage``) and ``record``:
  further FMU outputs recorded as ``fmu.<name>``.
* ``parameters`` and ``start_values``: name -> value, set before initialisation.

Time semantics: inputs are the state at t_n; after ``doStep(t_n, h)`` the outputs are held over
[t_n, t_n+1). Model Exchange FMUs are rejected (by choice: a contact model's stiff dynamics belong to its
own solver; export it as co-simulation). Units declared in the modelDescription are checked against
the contract's. Errors name the FMU, the call or variable and the simulation time; the FMU's log goes
to the ``cosim.fmu`` logger (the run's ``run.log``).
"""
from __future__ import annotations

import logging
import math
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import _Section
from .contract import StepResult, Wrench
from .errors import ConfigError, SimulationError
from .slave import ContactSlave
from .terrain import wheel_contact

LOG = logging.getLogger("cosim.fmu")

# expected unit per contract quantity (the first spelling is the one error messages name)
_UNITS = {"position": ("m",), "rotation": ("1", ""), "velocity": ("m/s",), "angular_velocity": ("rad/s", "1/s"),
          "terrain_point": ("m",), "terrain_normal": ("1", ""), "terrain_height": ("m",),
          "force": ("N",), "torque": ("N.m", "N*m", "Nm", "N·m")}
_SIZES = {"position": 3, "rotation": 9, "velocity": 3, "angular_velocity": 3, "terrain_point": 3,
          "terrain_normal": 3, "terrain_height": 1, "force": 3, "torque": 3}
_SOIL_UNITS = {"k_c_N_per_m_n1": None, "k_phi_N_per_m_n2": None, "n": ("1", ""), "cohesion_Pa": ("Pa", "N/m2"),
               "friction_angle_deg": ("deg",), "shear_modulus_K_m": ("m",), "density_kg_per_m3": ("kg/m3",)}
_FRAME_CHOICES = {"position": ("world",), "velocity": ("world", "wheel"), "angular_velocity": ("world", "wheel"),
                  "force": ("world", "wheel"), "torque": ("world", "wheel")}


@dataclass(frozen=True)
class Mapping:
    quantity: str
    variables: tuple[str, ...]
    frame: str = "world"
    option: str = ""  # rotation: form; force/torque: sign


@dataclass(frozen=True)
class FmuConfig:
    """A checked FMU slave configuration (from YAML ``contact: {type: fmu, ...}``)."""

    path: str
    inputs: tuple[Mapping, ...]
    outputs: tuple[Mapping, ...]
    soil_inputs: tuple[tuple[str, str], ...] = ()
    parameters: tuple[tuple[str, float], ...] = ()
    diagnostics: tuple[tuple[str, str], ...] = ()
    record: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, section, base_dir: Path) -> "FmuConfig":
        return read_fmu_config(section, base_dir)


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
        s = _Section(raw, parent.key_path(quantity))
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


def read_fmu_config(section, base_dir: Path) -> FmuConfig:
    from fmpy.model_description import read_model_description

    raw_path = section.string("path")
    path = Path(raw_path) if Path(raw_path).is_absolute() else Path(base_dir) / raw_path
    where = section.key_path("path")
    if not path.is_file():
        raise ConfigError(where, f"FMU file not found: {path}")
    if not zipfile.is_zipfile(path):
        raise ConfigError(where, f"{path.name} is not an FMU (not a zip archive)")
    try:
        description = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises several kinds for a broken modelDescription
        raise ConfigError(where, f"{path.name}: cannot read modelDescription.xml: {exc}") from None
    if description.coSimulation is None:
        kinds = "Model Exchange" if description.modelExchange is not None else "no interface"
        raise ConfigError(where, f"{path.name} offers {kinds} only; co-simulation is required (Model Exchange "
                                 f"FMUs are not supported: export the contact model as a co-simulation FMU)")
    _check_binary(path, description, where)
    variables = {v.name: v for v in description.modelVariables}

    inputs_section = section.section("inputs", required=True)
    inputs = []
    for quantity in ("position", "rotation", "velocity", "angular_velocity", "terrain_point", "terrain_normal",
                     "terrain_height"):
        if inputs_section.has(quantity) or quantity in ("position", "rotation", "velocity", "angular_velocity"):
            mapping = _read_mapping(inputs_section, quantity)
            _check_variables(path.name, variables, mapping, inputs_section.key_path(quantity), "input")
            inputs.append(mapping)
    soil_inputs = []
    if inputs_section.has("soil"):
        soil = inputs_section.section("soil")
        for key in list(soil.data):
            if key not in _SOIL_UNITS:
                raise ConfigError(soil.key_path(key), f"unknown soil field; known: {', '.join(_SOIL_UNITS)}")
            name = soil.string(key)
            mapping = Mapping("soil", (name,))
            _check_variables(path.name, variables, mapping, soil.key_path(key), "input", _SOIL_UNITS[key])
            soil_inputs.append((key, name))
        soil.done()
    inputs_section.done()

    outputs_section = section.section("outputs", required=True)
    outputs = []
    for quantity in ("force", "torque"):
        mapping = _read_mapping(outputs_section, quantity)
        _check_variables(path.name, variables, mapping, outputs_section.key_path(quantity), "output")
        outputs.append(mapping)
    outputs_section.done()

    parameters = []
    for key in ("parameters", "start_values"):
        values = section.section(key)
        for name in list(values.data):
            value = values.raw(name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(values.key_path(name), f"expected a number, got {value!r}")
            if name not in variables:
                raise ConfigError(values.key_path(name), f"FMU {path.name} has no variable {name!r}")
            if variables[name].causality == "output" or variables[name].variability == "constant":
                raise ConfigError(values.key_path(name), f"{name!r} of {path.name} is {variables[name].causality} "
                                                         f"{variables[name].variability}: it cannot be set")
            parameters.append((name, float(value)))
        values.done()

    diagnostics = []
    diag = section.section("diagnostics")
    for key in list(diag.data):
        name = diag.string(key)
        _check_variables(path.name, variables, Mapping("diagnostic", (name,)), diag.key_path(key), "output")
        diagnostics.append((key, name))
    diag.done()
    record = section.raw("record", [])
    if not isinstance(record, list) or not all(isinstance(r, str) for r in record):
        raise ConfigError(section.key_path("record"), f"expected a list of FMU output names, got {record!r}")
    for i, name in enumerate(record):
        _check_variables(path.name, variables, Mapping("record", (name,)), f"{section.key_path('record')}[{i}]",
                         "output")
    section.done()
    return FmuConfig(str(path), tuple(inputs), tuple(outputs), tuple(soil_inputs), tuple(parameters),
                     tuple(diagnostics), tuple(record))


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


def _check_variables(fmu_name, variables, mapping, where, causality, units=None):
    expected_units = _UNITS.get(mapping.quantity) if units is None else units
    for i, name in enumerate(mapping.variables):
        here = f"{where}[{i}]" if len(mapping.variables) > 1 else where
        variable = variables.get(name)
        if variable is None:
            raise ConfigError(here, f"FMU {fmu_name} has no variable {name!r}")
        if variable.causality != causality:
            raise ConfigError(here, f"{name!r} of {fmu_name} has causality {variable.causality!r}; "
                                    f"expected {causality!r}")
        if variable.type not in ("Real", "Float64"):
            raise ConfigError(here, f"{name!r} of {fmu_name} is {variable.type}; expected a Real/Float64")
        declared = getattr(variable, "declaredType", None)
        unit = variable.unit if variable.unit is not None else getattr(declared, "unit", None)
        if unit is not None and expected_units is not None and unit not in expected_units:
            raise ConfigError(here, f"{name!r} of {fmu_name} has unit {unit!r}; the contract's "
                                    f"{mapping.quantity} is in {expected_units[0]!r}")


# -- the slave -------------------------------------------------------------------------------------
class FmuSlave(ContactSlave):
    """Runs one FMU instance per wheel."""

    def __init__(self, config: FmuConfig):
        self.config = config
        self.name = Path(config.path).name
        self.diagnostic_names = tuple(k for k, _ in config.diagnostics) + tuple(f"fmu.{r}" for r in config.record)
        self.fmu = None
        self.unzipped = None
        self.time_s = 0.0

    # -- lifecycle ---------------------------------------------------------------------------------
    def setup(self, wheel, terrain):
        from fmpy import extract
        from fmpy.model_description import read_model_description

        super().setup(wheel, terrain)
        description = read_model_description(self.config.path, validate=False)
        self.description = description
        refs = {v.name: v.valueReference for v in description.modelVariables}
        self.unzipped = extract(self.config.path)
        common = dict(guid=description.guid, unzipDirectory=self.unzipped,
                      modelIdentifier=description.coSimulation.modelIdentifier,
                      instanceName=f"{wheel.wheel_id}")
        try:
            if description.fmiVersion.startswith("2"):
                self._instantiate_fmi2(common)
            else:
                self._instantiate_fmi3(common)
        except Exception as exc:
            self._release()
            raise SimulationError(f"FMU {self.name} of wheel {wheel.wheel_id!r}: instantiation failed: {exc}") from None
        by_quantity = {m.quantity: m for m in self.config.inputs}
        self.inputs = by_quantity
        input_refs = [refs[n] for m in self.config.inputs for n in m.variables] + \
                     [refs[n] for _, n in self.config.soil_inputs]
        self.soil_values = [float(getattr(terrain.soil, key)) for key, _ in self.config.soil_inputs]
        self.outputs = {m.quantity: m for m in self.config.outputs}
        output_refs = [refs[n] for m in self.config.outputs for n in m.variables] + \
                      [refs[n] for _, n in self.config.diagnostics] + [refs[n] for n in self.config.record]
        self.output_names = [n for m in self.config.outputs for n in m.variables] + \
                            [n for _, n in self.config.diagnostics] + list(self.config.record)
        self.parameter_refs = [refs[n] for n, _ in self.config.parameters]
        self.parameter_values = [v for _, v in self.config.parameters]
        self._bind_calls(input_refs, output_refs)

    def _instantiate_fmi2(self, common):
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks
        from ctypes import byref

        from fmpy.logging import addLoggerProxy

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log_fmi2)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        addLoggerProxy(byref(callbacks))
        self._callbacks = callbacks  # kept alive while the FMU may call it
        self.fmu = FMU2Slave(**common)
        self.fmu.instantiate(callbacks=callbacks, loggingOn=LOG.isEnabledFor(logging.DEBUG))
        self._set, self._get = self.fmu.setReal, self.fmu.getReal  # set-up only (parameters)
        self._call_names = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")

    def _instantiate_fmi3(self, common):
        from fmpy.fmi3 import FMU3Slave

        self.fmu = FMU3Slave(**common)
        self.fmu.instantiate(logMessage=self._log_fmi3, loggingOn=LOG.isEnabledFor(logging.DEBUG))
        self._set, self._get = self.fmu.setFloat64, self.fmu.getFloat64  # set-up only (parameters)
        self._call_names = ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64")

    def _bind_calls(self, input_refs, output_refs):
        """Per-step calls on preallocated ctypes buffers: fmpy's setReal/getReal build new arrays on
        every call, which alone cost more than the 20 us per wheel and step this adapter may add."""
        from ctypes import byref, c_double, c_uint32

        fmu, component = self.fmu, self.fmu.component
        n_in, n_out = len(input_refs), len(output_refs)
        vr_in, vr_out = (c_uint32 * n_in)(*input_refs), (c_uint32 * n_out)(*output_refs)
        self._in_values, out_values = (c_double * n_in)(), (c_double * n_out)()
        if self.description.fmiVersion.startswith("2"):
            set_real, do_step, get_real = fmu.fmi2SetReal, fmu.fmi2DoStep, fmu.fmi2GetReal

            def exchange(t, h):
                set_real(component, vr_in, n_in, self._in_values)
                self._call = 1
                do_step(component, t, h, 1)
                self._call = 2
                get_real(component, vr_out, n_out, out_values)
                return out_values[:]
        else:
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64

            set_float, do_step, get_float = fmu.fmi3SetFloat64, fmu.fmi3DoStep, fmu.fmi3GetFloat64
            flags = [fmi3Boolean() for _ in range(3)]
            last = fmi3Float64()

            def exchange(t, h):
                set_float(component, vr_in, n_in, self._in_values, n_in)
                self._call = 1
                do_step(component, t, h, fmi3Boolean(True), byref(flags[0]), byref(flags[1]), byref(flags[2]),
                        byref(last))
                if flags[1].value:
                    raise SimulationError(f"FMU {self.name}: fmi3DoStep asked to terminate at t={t:.6g} s")
                self._call = 2
                get_float(component, vr_out, n_out, out_values, n_out)
                return out_values[:]
        self._exchange = exchange

    def _log_fmi2(self, env, instance, status, category, message):
        self._log(status, category, message)

    def _log_fmi3(self, env, status, category, message):
        self._log(status, category, message)

    def _log(self, status, category, message):
        level = logging.INFO if status <= 1 else logging.WARNING if status == 2 else logging.ERROR
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        cat = category.decode() if isinstance(category, bytes) else category
        LOG.log(level, "FMU %s (wheel %s) [%s] t=%.6g s: %s", self.name, self.wheel.wheel_id, cat, self.time_s, text)

    def start(self, t0_s):
        self.time_s = t0_s
        try:
            if self.parameter_refs:
                self._set(self.parameter_refs, self.parameter_values)
            if self.description.fmiVersion.startswith("2"):
                self.fmu.setupExperiment(startTime=t0_s)
                self.fmu.enterInitializationMode()
                self.fmu.exitInitializationMode()
            else:
                self.fmu.enterInitializationMode(startTime=t0_s)
                self.fmu.exitInitializationMode()
        except Exception as exc:
            raise SimulationError(f"FMU {self.name} of wheel {self.wheel.wheel_id!r}: initialisation failed at "
                                  f"t={t0_s:.6g} s: {exc}") from None

    def end(self):
        if self.fmu is not None:
            try:
                self.fmu.terminate()
            except Exception:  # already failed: freeing it is all that is left to do
                pass
        self._release()

    def _release(self):
        if self.fmu is not None:
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
            self.fmu = None
        if self.unzipped:
            shutil.rmtree(self.unzipped, ignore_errors=True)
            self.unzipped = None

    # -- stepping ----------------------------------------------------------------------------------
    def _input_values(self, state):
        rotation = state.rotation  # body -> world
        values = []
        for quantity, m in self.inputs.items():
            if quantity == "position":
                values += state.position_m.tolist()
            elif quantity == "rotation":
                matrix = rotation.T if m.option == "world_to_body" else rotation
                values += matrix.reshape(9).tolist()
            elif quantity == "velocity":
                v = state.velocity_m_per_s
                values += (rotation.T @ v if m.frame == "wheel" else v).tolist()
            elif quantity == "angular_velocity":
                w = state.angular_velocity_rad_per_s
                values += (rotation.T @ w if m.frame == "wheel" else w).tolist()
            else:
                values += self._terrain_values(quantity, state)
        return values + self.soil_values

    def _terrain_values(self, quantity, state):
        if self._plane is None:
            c, a, tr = state.position_m, state.axle, self.terrain
            self._plane = wheel_contact(c[0], c[1], c[2], a[0], a[1], a[2], self.wheel.radius_m, self.wheel.width_m,
                                        tr.heights, tr.x_min_m, tr.y_min_m, tr.spacing_m)
        _, nx, ny, nz, px, py, pz, _ = self._plane
        if quantity == "terrain_point":
            return [px, py, pz]
        if quantity == "terrain_normal":
            return [nx, ny, nz]
        return [self.terrain.height_at(state.position_m[0], state.position_m[1])]

    def do_step(self, t_s, step_s, state):
        self.time_s = t_s
        self._plane = None
        self._call = 0
        try:
            self._in_values[:] = self._input_values(state)
            values = self._exchange(t_s, step_s)
        except SimulationError:
            raise
        except Exception as exc:
            raise SimulationError(f"FMU {self.name} of wheel {self.wheel.wheel_id!r}: {self._call_names[self._call]} "
                                  f"failed at t={t_s:.6g} s: {exc}") from None
        if not math.isfinite(sum(values)):
            bad = next(n for n, v in zip(self.output_names, values) if not math.isfinite(v))
            raise SimulationError(f"FMU {self.name} of wheel {self.wheel.wheel_id!r}: output {bad!r} is not finite "
                                  f"after {self._call_names[1]} at t={t_s:.6g} s")
        force = self._to_world(np.array(values[0:3]), self.outputs["force"], state)
        torque = self._to_world(np.array(values[3:6]), self.outputs["torque"], state)
        return StepResult(Wrench(force, torque), dict(zip(self.diagnostic_names, values[6:])))

    @staticmethod
    def _to_world(vector, mapping, state):
        if mapping.frame == "wheel":
            vector = state.rotation @ vector
        return -vector if mapping.option == "cut" else vector

