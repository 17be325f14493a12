"""A kinematic master for unit tests of the orchestrator: no Exudyn, wheels moving at a set velocity.

It answers the Master protocol (cosim.orchestrator.Master): ``advance`` calls back at every communication
point, the wheel states follow from its own step counter (x = x0 + v n h, upright wheels spinning at
v / R), and every wrench it is given is kept, per step, in ``applied``. ``log`` (shared with the test slaves
if given) records the protocol calls in order.
"""
from __future__ import annotations

import numpy as np

from cosim.contract import WheelSpec, WheelState


class KinematicMaster:
    def __init__(self, start_positions_m: dict, velocity_m_per_s=(0.0, 0.0, 0.0), radius_m=0.125, width_m=0.1,
                 log=None):
        self.wheel_ids = list(start_positions_m)
        self.start_positions_m = {wid: np.asarray(p, dtype=float) for wid, p in start_positions_m.items()}
        self.velocity_m_per_s = np.asarray(velocity_m_per_s, dtype=float)
        self.radius_m, self.width_m = radius_m, width_m
        self.log = [] if log is None else log
        self.applied: list[dict[str, np.ndarray]] = []  # per step: wheel id -> wrench (force 3, torque 3)
        self.asked_times_s: list[float] = []  # every t_s wheel_states was called with
        self.steps_done = 0  # the master's own counter: its state is that of step steps_done
        self.step_s = 0.0
        self.ended = 0

    def wheel_specs(self) -> list[WheelSpec]:
        return [WheelSpec(wid, self.radius_m, self.width_m, mass_kg=2.0, supported_mass_kg=10.0)
                for wid in self.wheel_ids]

    def wheel_states(self, t_s: float) -> list[WheelState]:
        self.log.append(("master.wheel_states", t_s))
        self.asked_times_s.append(t_s)
        travel = self.velocity_m_per_s * (self.steps_done * self.step_s)
        spin = np.array([0.0, self.velocity_m_per_s[0] / self.radius_m, 0.0])
        return [WheelState(wid, t_s, self.start_positions_m[wid] + travel, np.eye(3), self.velocity_m_per_s.copy(),
                           spin.copy()) for wid in self.wheel_ids]

    def apply_wrenches(self, wrenches) -> None:
        self.log.append(("master.apply_wrenches", self.steps_done))
        self.applied.append({wid: w.to_array() for wid, w in zip(self.wheel_ids, wrenches)})

    def observe(self) -> dict[str, float]:
        return {"mock.steps_done": float(self.steps_done)}

    def advance(self, t0_s: float, step_s: float, n_steps: int, at_communication_point) -> None:
        self.log.append(("master.advance", t0_s))
        self.step_s = step_s
        for n in range(n_steps):
            self.steps_done = n
            at_communication_point(n)
        self.steps_done = n_steps

    def end(self) -> None:
        self.log.append(("master.end", None))
        self.ended += 1
