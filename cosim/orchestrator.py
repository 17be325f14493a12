"""The fixed-step co-simulation algorithm.

One communication (macro) step n, t_n = t0 + n*h (integer counter, never accumulated)::

    master state at t_n --> wheel_states(t_n) --> slave.do_step(t_n, h, state_i)  (every wheel, any order)
                                                        |  (deforming slaves stage terrain changes)
                                              terrain.commit()   (once, sorted by owner)
                                                        |
                         master.apply_wrenches(w_i)  -> held constant over [t_n, t_n+1)
                                                        |
                         master integrates [t_n, t_n+1) in `substeps` solver steps

The master owns the integration loop (Exudyn's solver) and calls ``macro_step(n)`` at every t_n; the
orchestrator owns time, the terrain, the slaves and the observers. After the run (also a failed one) every
slave's ``end()`` and then the master's ``end()`` are called, and the observers are closed.
"""
from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np

from .contract import StepResult, WheelSpec, WheelState, Wrench
from .errors import SimulationError, SolverError
from .interrupt import PENDING
from .slave import SlaveProxy
from .terrain import HeightField



class Master(Protocol):
    wheel_ids: list[str]

    def wheel_specs(self) -> list[WheelSpec]: ...

    def wheel_states(self, t_s: float) -> list[WheelState]: ...

    def apply_wrenches(self, wrenches: Sequence[Wrench]) -> None: ...

    def observe(self) -> dict[str, float]: ...

    def advance(self, t0_s: float, step_s: float, n_steps: int, at_communication_point) -> None: ...

    def end(self) -> None: ...


class Observer(Protocol):
    def on_step(self, n: int, t_s: float, states: Sequence[WheelState], results: Sequence[StepResult],
                master: Master) -> None: ...

    def close(self, error: BaseException | None) -> None: ...


class FixedStepOrchestrator:
    def __init__(self, master: Master, slaves: Sequence[SlaveProxy], terrain: HeightField, step_s: float,
                 n_steps: int, t0_s: float = 0.0, observers: Sequence[Observer] = ()):
        if [s.wheel_id for s in slaves] != list(master.wheel_ids):
            raise ValueError("slaves must be given in the master's wheel order")
        self.master, self.slaves, self.terrain = master, list(slaves), terrain
        self.step_s, self.n_steps, self.t0_s = float(step_s), int(n_steps), float(t0_s)
        self.observers = list(observers)
        self.last_results: list[StepResult] = []
        self.steps_done = 0

    def time(self, n: int) -> float:
        return self.t0_s + n * self.step_s

    def run(self) -> None:
        error = None
        try:
            for proxy, spec in zip(self.slaves, self.master.wheel_specs()):
                proxy.setup(spec, self.terrain)
                proxy.start(self.t0_s)
            self.master.advance(self.t0_s, self.step_s, self.n_steps, self.macro_step)
            self._observe(self.n_steps, self.master.wheel_states(self.time(self.n_steps)), self.last_results)
        except SolverError as exc:
            error = SimulationError(f"{exc}; {self.divergence_hint()}")
            raise error from None
        except BaseException as exc:
            error = exc
            raise
        finally:
            try:
                for proxy in self.slaves:
                    proxy.end()
                self.master.end()
            finally:
                self._close_observers(error)

    def divergence_hint(self) -> str:
        """Which wheel most likely made the master's solver fail, and what to change."""
        if not self.last_results:
            return "no contact wrench applied yet, so the multibody model itself failed"
        forces = [float(np.linalg.norm(r.wrench.force_N)) for r in self.last_results]
        k = int(np.argmax(forces))
        proxy = self.slaves[k]
        return (f"largest contact force on wheel {proxy.wheel_id!r} ({proxy.kind}): {forces[k]:.3g} N; its contact "
                f"is probably too stiff for the step h = {self.step_s:g} s: lower its stiffness "
                f"({proxy.info.stiffness_parameter or 'contact parameters'}) or simulation.communication_step_s")

    def macro_step(self, n: int) -> None:
        t = self.time(n)
        if PENDING.signal_name is not None:  # SIGINT/SIGTERM noted by cosim.interrupt: stop here, in plain Python
            raise PENDING.stop(t)
        states = self.master.wheel_states(t)
        self._check_on_terrain(states, t)
        results = [proxy.do_step(t, self.step_s, state) for proxy, state in zip(self.slaves, states)]
        self.terrain.commit()
        self.master.apply_wrenches([r.wrench for r in results])
        self._observe(n, states, results)
        self.last_results = results
        self.steps_done = n + 1

    def _close_observers(self, error):
        """Close every observer even if one fails (a full disk must not leave the CSV unflushed); the first
        failure is raised unless the run already failed."""
        first = None
        for observer in self.observers:
            try:
                observer.close(error)
            except Exception as exc:
                first = first or exc
        if first is not None and error is None:
            raise first

    def _observe(self, n, states, results):
        t = self.time(n)
        for observer in self.observers:
            observer.on_step(n, t, states, results, self.master)

    def _check_on_terrain(self, states, t):
        for state in states:
            x, y = state.position_m[0], state.position_m[1]
            if not self.terrain.contains(x, y):
                tr = self.terrain
                raise SimulationError(
                    f"wheel {state.wheel_id!r} left the terrain extent at t={t:.6g} s: centre at x={x:.4g} m, "
                    f"y={y:.4g} m; terrain spans x in [{tr.x_min_m:.4g}, {tr.x_max_m:.4g}] m, "
                    f"y in [{tr.y_min_m:.4g}, {tr.y_max_m:.4g}] m")
