"""The Exudyn rover: a chassis and N wheels on revolute joints, built from plain parameters.

Model (world frame of cosim.contract: z up, x forward, y left):

* chassis: a rigid box (mass, size) whose centre starts at (start_x, start_y, z0), z0 chosen so that
  the lowest wheel rim point is ``clearance_m`` above the terrain; optionally fixed to the ground
  (``fixed_chassis``, benchmarks). ``planar`` models (single tracks) use master.planar instead;
* wheels: rigid cylinders (axis y), each on a revolute joint about the chassis y axis at its mounting
  point (chassis frame offsets);
* drive: per wheel a torsional spring-damper between chassis and wheel used as a velocity servo,
  torque = gain (omega_set - omega), evaluated implicitly by the solver (stable for any gain). Its
  torque limit is enforced once per communication step by capping the gain at limit / |omega error|
  (see _Drive.update). Torque mode applies a constant torque; free mode none. The reaction acts on
  the chassis;
* contact: one force and one torque load per wheel at the wheel centre (world frame), created once
  and updated once per communication step with SetLoadParameter, never a Python function evaluated
  inside Newton iterations. Note: the implicit integrators weigh the load at both ends of a solver
  step, so a value set at t_n acts over [t_n, t_n+1) as the mean of the old and the new value (the
  total impulse is exact, the response lags by half a step); slaves with stiff forces predict ahead
  (contact_slaves.penalty).

Stepping: Exudyn's solver owns the integration loop; a pre-step function calls back the orchestrator
at every communication point (every ``substeps`` solver steps). Measured here: 22 us per step for the
two-wheel rover, against 112 us when re-initialising the solver for each macro step
(InitializeSolverInitialConditions + SolveSteps, the gym-interface pattern), so the callback form
is what makes a 1 ms co-simulation step cheap. Time still comes from the orchestrator's integer step
counter; the callback checks that Exudyn's time agrees.
"""
from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np

import exudyn as exu
from exudyn.utilities import InertiaCuboid, InertiaCylinder, MarkerBodyRigid, LoadForceVector, \
    LoadTorqueVector, ObjectConnectorTorsionalSpringDamper, RotationMatrixX

from cosim._jit import njit
from cosim.contract import WheelSpec, WheelState
from cosim.errors import SimulationError, SolverError

_OUT = exu.OutputVariableType
_AXLE_Z_TO_Y = RotationMatrixX(-math.pi / 2)  # torsional connectors act about their local z axis
# Lie-group rotation-vector nodes: no Euler-parameter constraint, measured 22 us per solver step for the
# two-wheel rover against 34 us with Euler parameters (benchmarks/), and no singularity as wheels spin.
_NODE_TYPE = exu.NodeType.RotationRotationVector
# The pre-step callback allocates a few small arrays per step by design (wheel states); Exudyn would warn
# that "user functions allocate memory", which is expected here.
exu.solver.solverCheckMemoryAllocationsThreshold = max(exu.solver.solverCheckMemoryAllocationsThreshold, 10**12)


@dataclass(frozen=True)
class DriveParameters:
    mode: str = "velocity"  # velocity | torque | free
    angular_velocity_rad_per_s: float = 1.0
    torque_limit_Nm: float = 30.0
    servo_gain_Nm_s_per_rad: float = 200.0
    torque_Nm: float = 0.0  # torque mode: constant drive torque about the axle


@dataclass(frozen=True)
class WheelParameters:
    wheel_id: str
    mount_position_m: tuple[float, float, float]  # in the chassis frame, from the chassis centre
    radius_m: float = 0.125
    width_m: float = 0.125
    mass_kg: float = 2.0
    grouser_count: int = 12
    grouser_height_m: float = 0.010
    drive: DriveParameters = field(default_factory=DriveParameters)


@dataclass(frozen=True)
class RoverParameters:
    wheels: tuple[WheelParameters, ...]
    chassis_mass_kg: float = 46.0
    chassis_size_m: tuple[float, float, float] = (0.6, 0.3, 0.1)
    start_x_m: float = 0.5
    start_y_m: float = 0.0
    clearance_m: float = 0.0
    initial_speed_m_per_s: float = 0.0
    fixed_chassis: bool = False
    # Motion in the x-z plane only (master.planar): the paper's two-wheel single track stands for one
    # side of a symmetric rover and is, on its own in 3D, a bicycle that falls over.
    planar: bool = False
    gravity_m_per_s2: float = 9.81

    @property
    def total_mass_kg(self) -> float:
        return self.chassis_mass_kg + sum(w.mass_kg for w in self.wheels)


@dataclass(frozen=True)
class SolverParameters:
    substeps: int = 1
    integrator: str = "generalized_alpha"  # generalized_alpha | trapezoidal
    spectral_radius: float = 0.8
    # Newton stops when the residual has dropped by this factor. 1e-6 instead of Exudyn's 1e-8 saves
    # about 30 % of the solver's time (24 -> 16 us per step here); over the 30 s default scenario it
    # changes chassis x by 1.2e-6 m and wheel loads by 3e-6 relative, far below the O(h) coupling error.
    newton_relative_tolerance: float = 1e-6


@njit
def rotation_vector_states(q, q_t, q_ref, first_indices):
    """Pose and twist of rotation-vector nodes straight from the system coordinates.

    Node coordinates: displacement (3) and rotation vector (3) on top of the reference; velocity
    coordinates: translational velocity (3, world) and angular velocity (3, body frame). One call for all
    wheels replaces four GetNodeOutput calls per wheel (measured 7.7 -> ~2 us for two wheels);
    tests/test_master.py checks it against GetNodeOutput.
    """
    count = first_indices.size
    positions = np.empty((count, 3))
    rotations = np.empty((count, 3, 3))
    velocities = np.empty((count, 3))
    omegas = np.empty((count, 3))
    for k in range(count):
        i = first_indices[k]
        for a in range(3):
            positions[k, a] = q_ref[i + a] + q[i + a]
            velocities[k, a] = q_t[i + a]
        rx, ry, rz = q_ref[i + 3] + q[i + 3], q_ref[i + 4] + q[i + 4], q_ref[i + 5] + q[i + 5]
        angle = math.sqrt(rx * rx + ry * ry + rz * rz)
        if angle < 1e-12:
            s, c1 = 1.0, 0.5  # sin(a)/a and (1 - cos a)/a^2 in the limit
        else:
            s, c1 = math.sin(angle) / angle, (1.0 - math.cos(angle)) / (angle * angle)
        # Rodrigues: R = I + s [r]x + c1 [r]x^2
        r = rotations[k]
        r[0, 0] = 1.0 - c1 * (ry * ry + rz * rz)
        r[1, 1] = 1.0 - c1 * (rx * rx + rz * rz)
        r[2, 2] = 1.0 - c1 * (rx * rx + ry * ry)
        r[0, 1] = -s * rz + c1 * rx * ry
        r[1, 0] = s * rz + c1 * rx * ry
        r[0, 2] = s * ry + c1 * rx * rz
        r[2, 0] = -s * ry + c1 * rx * rz
        r[1, 2] = -s * rx + c1 * ry * rz
        r[2, 1] = s * rx + c1 * ry * rz
        wx, wy, wz = q_t[i + 3], q_t[i + 4], q_t[i + 5]
        for a in range(3):
            omegas[k, a] = r[a, 0] * wx + r[a, 1] * wy + r[a, 2] * wz
    return positions, rotations, velocities, omegas


class _Drive:
    """One wheel's servo on a torsional spring-damper connector (3D): its gain cap and readings."""

    def __init__(self, mbs, connector, params: DriveParameters):
        self.mbs, self.connector, self.params = mbs, connector, params
        self.gain = params.servo_gain_Nm_s_per_rad
        if params.mode == "torque":
            self._set(0.0, params.torque_Nm)
        elif params.mode == "free":
            self._set(0.0, 0.0)
        else:
            self._set(params.servo_gain_Nm_s_per_rad, 0.0)

    def _set(self, gain, constant_torque_on_wheel):
        self.mbs.SetObjectParameter(self.connector, "damping", gain)
        # connector torque acts on marker 1 (wheel) with the opposite sign
        self.mbs.SetObjectParameter(self.connector, "torque", -constant_torque_on_wheel)

    def relative_spin(self) -> float:
        """Wheel spin about its axle relative to the chassis (rad/s, + = forward)."""
        return float(self.mbs.GetObjectOutput(self.connector, _OUT.AngularVelocityLocal))

    def torque_on_wheel(self) -> float:
        return -float(self.mbs.GetObjectOutput(self.connector, _OUT.TorqueLocal))

    def update(self) -> None:
        """Cap the servo's damping at limit / |speed error|, once per communication step.

        The servo stays an implicit damper (stable for any gain) and its torque cannot exceed the limit
        by more than the change of the speed error within one step. Switching to a constant torque instead
        chatters: an explicit torque of the limit changes a free wheel's speed by limit h / I per step,
        more than the servo's linear range limit / gain unless gain < I / h (16 N m s/rad here).
        """
        p = self.params
        error = p.angular_velocity_rad_per_s - self.relative_spin()
        gain = p.servo_gain_Nm_s_per_rad
        if gain * abs(error) > p.torque_limit_Nm:
            gain = p.torque_limit_Nm / abs(error)
        if gain != self.gain:
            self.mbs.SetObjectParameter(self.connector, "damping", gain)
            self.gain = gain


@contextlib.contextmanager
def _exudyn_console_to_log():
    """Exudyn prints a failed solve's banner and hints on stdout; send them to the run's log instead."""
    fd, name = tempfile.mkstemp(prefix="exudyn_", suffix=".txt")
    was_printing = exu.config.printToConsole
    exu.SetWriteToFile(name, True, False, True)  # flushed at every print: else Exudyn's file stays empty
    with contextlib.suppress(PermissionError):  # POSIX: both handles stay valid, nothing is left if killed
        os.unlink(name)
    exu.config.SetDictionary({"printToConsole": False})
    try:
        yield
    finally:
        exu.config.SetDictionary({"printToConsole": was_printing})
        exu.SetWriteToFile("", False)
        with os.fdopen(fd, encoding="utf-8", errors="replace") as said:
            text = " ".join(filter(None, (line.strip().strip("* ") for line in said)))
        if os.path.exists(name):
            os.unlink(name)
        if text:
            logging.getLogger("cosim.exudyn").warning("Exudyn said: %s", text)


@functools.lru_cache(maxsize=8)
def _box_corners_local(size_m: tuple) -> np.ndarray:
    half = 0.5 * np.asarray(size_m, dtype=float)
    return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half


def box_corners_world(size_m: tuple, position_m, rotation) -> np.ndarray:
    """The 8 corners (8 x 3, world frame) of a box of ``size_m`` centred at ``position_m``, turned by ``rotation``."""
    return np.asarray(position_m) + _box_corners_local(tuple(size_m)) @ np.asarray(rotation).T


class ExudynMaster:
    """What every Exudyn master shares: the system, the solver settings and the time loop.

    A subclass builds its model in ``_build`` (and sets ``wheel_ids``) and may change its loads and
    drive settings in ``_update_controls``, which runs once per communication point, before the
    orchestrator's macro step; never inside Newton iterations.
    """

    def __init__(self, params, solver: SolverParameters, ground_surface):
        """``ground_surface(x, y) -> (height_m, upward unit normal)`` places the model on the terrain."""
        self.params, self.solver_params = params, solver
        self.SC = exu.SystemContainer()
        self.mbs = self.SC.AddSystem()
        self._build(ground_surface)

    def _build(self, ground_surface):
        raise NotImplementedError

    def _update_controls(self, t_s: float) -> None:
        """Once per communication point t_s, before the wrenches of that step are applied."""

    # -- time --------------------------------------------------------------------------------------
    def advance(self, t0_s: float, step_s: float, n_steps: int, at_communication_point) -> None:
        """Integrate over n_steps communication steps, calling ``at_communication_point(n)`` at each t_n.

        The solver step is step_s / substeps; wrenches applied in the callback are held over the step.
        """
        substeps = self.solver_params.substeps
        solver_step = step_s / substeps
        settings = self._settings(t0_s, step_s, n_steps)
        calls = [0]
        failure = []

        def pre_step(mbs, t):
            k = calls[0]
            calls[0] += 1
            if k % substeps:
                return True
            n = k // substeps
            # Exudyn calls the pre-step function with the time the step ends at; the state is still t_n
            expected_end = t0_s + (k + 1) * solver_step
            if abs(t - expected_end) > 1e-9 * max(1.0, abs(expected_end)):
                failure.append(SimulationError(f"Exudyn step ending at {t:.9g} s differs from the step counter's "
                                               f"{expected_end:.9g} s (step {n}); the solver must not adapt its step"))
                return False
            try:
                self._update_controls(t0_s + n * step_s)
                at_communication_point(n)
            except BaseException as exc:  # handed back to the caller after the solver returns
                failure.append(exc)
                return False
            return True

        self.mbs.SetPreStepUserFunction(pre_step)
        try:
            with _exudyn_console_to_log():
                ok = self.mbs.SolveDynamic(settings, solverType=exu.DynamicSolverType.GeneralizedAlpha,
                                           showHints=False, showCausingItems=False)
        except Exception as exc:
            if failure:
                raise failure[0] from None
            ok, said = False, str(exc)
        else:
            said = "Newton did not converge"
        finally:
            self.mbs.SetPreStepUserFunction(0)
        if failure:
            raise failure[0]
        if not ok or calls[0] < n_steps * substeps:
            t_fail = t0_s + calls[0] * solver_step
            raise SolverError(f"Exudyn solver failed at t={t_fail:.6g} s ({said})", t_fail)
        self._update_controls(t0_s + n_steps * step_s)  # t_N is observed like every other communication point

    def _settings(self, t0_s, step_s, n_steps):
        s = exu.SimulationSettings()
        ti = s.timeIntegration
        ti.startTime = t0_s
        ti.endTime = t0_s + n_steps * step_s
        ti.numberOfSteps = n_steps * self.solver_params.substeps
        ti.verboseMode = 0
        ti.adaptiveStep = False
        ti.newton.useModifiedNewton = True
        ti.newton.relativeTolerance = self.solver_params.newton_relative_tolerance
        ti.generalizedAlpha.spectralRadius = self.solver_params.spectral_radius
        if self.solver_params.integrator == "trapezoidal":
            ti.generalizedAlpha.useNewmark = True
            ti.generalizedAlpha.useIndex2Constraints = True
        s.solution.file.write = False
        s.solution.sensors.active = False
        s.show.computationTime = False
        s.show.statistics = False
        return s


class RoverMaster(ExudynMaster):
    """What the 3D and the planar rover share: set-up data, start placement and drives."""

    def __init__(self, params: RoverParameters, solver: SolverParameters, ground_surface):
        self.wheel_ids = [w.wheel_id for w in params.wheels]
        self.drives: list = []
        super().__init__(params, solver, ground_surface)

    def _start_height(self, ground_surface, wheel: WheelParameters) -> float:
        """Chassis height at which this wheel's rim is ``clearance_m`` from the local surface plane."""
        p = self.params
        height, normal = ground_surface(p.start_x_m + wheel.mount_position_m[0], p.start_y_m + wheel.mount_position_m[1])
        # an upright wheel touches a plane of normal n at R / n_z above the surface point below its centre
        return height + (wheel.radius_m + p.clearance_m) / normal[2] - wheel.mount_position_m[2]

    def _start_centre(self, ground_surface) -> np.ndarray:
        p = self.params
        return np.array([p.start_x_m, p.start_y_m, max(self._start_height(ground_surface, w) for w in p.wheels)])

    def wheel_specs(self) -> list[WheelSpec]:
        p = self.params
        share = p.total_mass_kg / len(p.wheels)
        return [WheelSpec(w.wheel_id, w.radius_m, w.width_m, w.mass_kg, w.grouser_count, w.grouser_height_m,
                          supported_mass_kg=share, gravity_m_per_s2=p.gravity_m_per_s2) for w in p.wheels]

    def _update_controls(self, t_s: float) -> None:
        for drive in self.drives:
            if drive.params.mode == "velocity":
                drive.update()


def build_rover(params: RoverParameters, solver: SolverParameters, ground_surface) -> RoverMaster:
    """The 3D rover, or the planar one for ``params.planar``."""
    if params.planar:
        from .planar import PlanarExudynRover

        return PlanarExudynRover(params, solver, ground_surface)
    return ExudynRover(params, solver, ground_surface)


class ExudynRover(RoverMaster):
    """The 3D master: builds the rover, exposes wheel states, applies wrenches, advances time."""

    # -- model -----------------------------------------------------------------------------------
    def _build(self, ground_surface):
        p, mbs = self.params, self.mbs
        gravity = [0.0, 0.0, -p.gravity_m_per_s2]
        centre = self._start_centre(ground_surface)
        v0 = [p.initial_speed_m_per_s, 0.0, 0.0]
        chassis_density = p.chassis_mass_kg / float(np.prod(p.chassis_size_m))
        self.chassis = mbs.CreateRigidBody(inertia=InertiaCuboid(chassis_density, list(p.chassis_size_m)),
                                           referencePosition=list(centre), initialVelocity=v0, gravity=gravity,
                                           nodeType=_NODE_TYPE)
        self.chassis_node = mbs.GetObject(self.chassis)["nodeNumber"]
        if p.fixed_chassis:
            mbs.CreateGenericJoint(itemNumbers=[mbs.CreateGround(), self.chassis], position=list(centre),
                                   constrainedAxes=[1, 1, 1, 1, 1, 1], useGlobalFrame=True)
        self.wheel_nodes, self.force_loads, self.torque_loads, self.drives = [], [], [], []
        for w in p.wheels:
            mount = centre + np.array(w.mount_position_m)
            volume = math.pi * w.radius_m ** 2 * w.width_m
            body = mbs.CreateRigidBody(
                inertia=InertiaCylinder(w.mass_kg / volume, w.width_m, w.radius_m, axis=1),
                referencePosition=list(mount), initialVelocity=v0,
                initialAngularVelocity=[0.0, p.initial_speed_m_per_s / w.radius_m, 0.0], gravity=gravity,
                nodeType=_NODE_TYPE)
            mbs.CreateRevoluteJoint(itemNumbers=[self.chassis, body], position=list(mount), axis=[0, 1, 0],
                                    useGlobalFrame=True)
            centre_marker = mbs.AddMarker(MarkerBodyRigid(bodyNumber=body, localPosition=[0.0, 0.0, 0.0]))
            self.force_loads.append(mbs.AddLoad(LoadForceVector(markerNumber=centre_marker, loadVector=[0, 0, 0])))
            self.torque_loads.append(mbs.AddLoad(LoadTorqueVector(markerNumber=centre_marker, loadVector=[0, 0, 0])))
            on_chassis = mbs.AddMarker(MarkerBodyRigid(
                bodyNumber=self.chassis, localHT=exu.HT(rotation=_AXLE_Z_TO_Y, translation=list(w.mount_position_m))))
            on_wheel = mbs.AddMarker(MarkerBodyRigid(bodyNumber=body, localHT=exu.HT(rotation=_AXLE_Z_TO_Y,
                                                                                     translation=[0, 0, 0])))
            connector = mbs.AddObject(ObjectConnectorTorsionalSpringDamper(
                markerNumbers=[on_chassis, on_wheel], velocityOffset=w.drive.angular_velocity_rad_per_s))
            self.drives.append(_Drive(mbs, connector, w.drive))
            self.wheel_nodes.append(mbs.GetObject(body)["nodeNumber"])
        mbs.Assemble()
        self._wheel_indices = np.array([mbs.GetNodeODE2Index(n) for n in self.wheel_nodes], dtype=np.int64)
        self._q_ref = np.asarray(mbs.systemData.GetODE2Coordinates(configuration=exu.ConfigurationType.Reference))

    # -- coupling --------------------------------------------------------------------------------
    def wheel_states(self, t_s: float) -> list[WheelState]:
        data = self.mbs.systemData
        positions, rotations, velocities, omegas = rotation_vector_states(
            data.GetODE2Coordinates(), data.GetODE2Coordinates_t(), self._q_ref, self._wheel_indices)
        return [WheelState(wid, t_s, positions[k], rotations[k], velocities[k], omegas[k])
                for k, wid in enumerate(self.wheel_ids)]

    def apply_wrenches(self, wrenches) -> None:
        set_load = self.mbs.SetLoadParameter
        for force_load, torque_load, wrench in zip(self.force_loads, self.torque_loads, wrenches):
            set_load(force_load, "loadVector", wrench.force_N)
            set_load(torque_load, "loadVector", wrench.torque_Nm)

    def chassis_corners_m(self) -> np.ndarray:
        """The chassis box's corners in the world frame (8 x 3), for the run-time plausibility checks."""
        get = self.mbs.GetNodeOutput
        rotation = np.reshape(get(self.chassis_node, _OUT.RotationMatrix), (3, 3))
        return box_corners_world(self.params.chassis_size_m, get(self.chassis_node, _OUT.Position), rotation)

    def observe(self) -> dict[str, float]:
        """Chassis state and drive torques for the recorder (SI units in the names)."""
        get = self.mbs.GetNodeOutput
        pos = get(self.chassis_node, _OUT.Position)
        vel = get(self.chassis_node, _OUT.Velocity)
        row = {"chassis.x_m": pos[0], "chassis.y_m": pos[1], "chassis.z_m": pos[2],
               "chassis.vx_m_per_s": vel[0], "chassis.vy_m_per_s": vel[1], "chassis.vz_m_per_s": vel[2],
               "chassis.speed_m_per_s": float(np.linalg.norm(vel))}
        for wid, drive in zip(self.wheel_ids, self.drives):
            row[f"{wid}.drive_torque_Nm"] = drive.torque_on_wheel()
        return row
