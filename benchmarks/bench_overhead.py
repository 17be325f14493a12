"""The per-step exchange overhead of the co-simulation loop against Exudyn alone, its floor and its jitter.

One run on the paper rover (examples/paper_rover.yaml: planar, 1 ms communication steps). Every figure is
cpu/sim (time.process_time seconds per simulated second, stepping only) and its ratio to (a):
  (a) Exudyn alone: the rover master built as cosim_app.scenario builds it (held chassis, as the floor),
      solved by one SolveDynamic with the master's own simulation settings and no pre-step function;
      the whole SolveDynamic call is timed (its initialisation included);
  (b) MBS floor: the same model through the orchestrator, ``contact: {type: none}``, held chassis;
  (c) Bekker-Bekker: the example as is; (d) SCM-Bekker: examples/scm_bekker.yaml; (e) SCM-SCM:
      examples/scm_scm.yaml; (b)-(e) as run_scenario reports them (the first step, with set-up and numba
      cache loading, excluded);
  (f) the contact kernels alone, on the wheel states an observer recorded in a short run of (c) and (e):
      every recorded step replayed through a fresh SlaveProxy per wheel (plane or window cut, slave, checks,
      staging; the terrain committed between steps, not timed) and through the bare compiled kernel the slave
      calls (bekker_wheel_step_into into BekkerSlave's preallocated out; scm_body_step_into into the arrays
      ScmSlave._result_for gives it) on the plane / window cut as the proxy cuts it (the cut timed on its own),
      summed over the wheels; timed with perf_counter around each call. "proxy step / bare kernel" per wheel
      thus compares the proxy's whole step with the very call inside it.
Cases (a)-(e) are interleaved per repeat and medians over ``--repeats`` are printed; a warm-up run of each
comes first (numba compilation / cache load), and (f) replays its first steps once untimed.
Per-step components of (b)-(e), from a separate instrumented run, all on perf_counter over the same steps
1..N-1 (step 0, with the numba cache load, left out): timers wrapped around master.wheel_states (state read),
master._update_controls (drive update: the servo gains, in the pre-step callback), every proxy.do_step
(slaves), the orchestrator's on-terrain check, terrain.commit, master.apply_wrenches (loads) and every
observer's on_step (observers); the total is the perf_counter difference read by an untimed observer, last in
the list, at the end of step 0 and of step N-1, and "rest" the total minus the components: Exudyn's
integration, the rest of the pre-step callback and the orchestrator's own code (with the young-generation
collection every GC_EVERY_STEPS). The timers add their own cost (about 0.1-0.2 us per wrapped call), so the
instrumented total is above the un-instrumented one.
What the floor is made of (why a target cannot go lower), in the same process after the
runs, with no other run or thread going: on the floor model (held paper rover, ``none`` contacts)
SolveDynamic without a pre-step function and with one returning True (interleaved, the minimum of
max(--repeats, 3) solves each; per solver step: Exudyn alone, and the callback as with minus without), and by
timeit (the minimum of PRIMITIVE_REPEATS repeats of PRIMITIVE_CALLS calls, with the arguments the loop passes)
one GetODE2Coordinates / GetODE2Coordinates_t (current, no copy, as the master reads them), one
SetLoadParameter, one SetObjectParameter (a servo gain), the numba dispatch of an empty compiled function
taking the arguments of planar_states, contact_plane_into, bekker_wheel_step_into and finite_sum,
time.process_time(), master.observe() and one CsvRecorder row (observe and the row text, written). A short
counting run (--record-time) of (b), (c) and (e) gives per step the loads the master sets (wrench arrays whose
bytes changed), the servo gain changes and the observer calls. From these, per component, what a macro step
cannot do without (irreducible_us): rest = Exudyn alone + the callback; state read = both coordinate reads +
one dispatch; drive update = one velocity read + a SetObjectParameter per gain change; slaves = per wheel one
compiled check (and for Bekker the plane cut's dispatch) + the bare kernels of (f); loads = the loads set x
SetLoadParameter; observers = (a CSV row + a clock read) / record_every_steps. The floor's sum is the "floor
lower bound", printed as a ratio to Exudyn alone next to the measured floor ratio. Each target of the issue
(floor <= 2.0, Bekker-Bekker <= 3.0, SCM-SCM <= 12 as ratios to (a); per SCM wheel proxy <= 1.2 x kernel) is
printed with this run's figure and "met", or "not met: held by" the component furthest above its irreducible
share (its figure), or, when the irreducible parts alone exceed the target, their largest one (target_verdict).
Jitter, skipped with ``--jitter-time 0``: (c) and (d) over ``--jitter-time`` simulated seconds
(the scenario's end time changed, nothing else: a run that stops early, e.g. the rover leaving the terrain, is
measured over the steps it did and the reason printed). An observer called every step, last in the list,
reads perf_counter and process_time (about 1.7 us) into preallocated arrays; a step's time is the difference
between consecutive calls: one whole communication period (Exudyn's integration, the exchange, the observers
due at that step, and the young-generation collection the orchestrator makes after the step before). The
final call, after the solver returned, is left out. Printed for wall and CPU time: p50, p99, p99.9 (numpy's
linear percentiles), max in us and the steps above 1 ms; the collector's runs in the loop (timed with
gc.callbacks, charged to the period they fall in); of the steps above 1 ms wall, how many also took more than
1 ms of CPU (the rest waited: other processes on the cores, blocking I/O), had a collection, or had observers
(each observer's on_step timed) above 0.5 ms; and the largest steps by step number. Each case runs twice:
with the orchestrator's collector policy (paused for the run, set-up frozen, young generation collected every
GC_EVERY_STEPS steps) and with Python's default collector (cosim.orchestrator.garbage_collected_between_steps
replaced by contextlib.nullcontext and GC_EVERY_STEPS by sys.maxsize for that run: only step 0 collects).
Usage: python benchmarks/bench_overhead.py [--repeats N] [--end-time S] [--record-time S] [--jitter-time S]
       [--json PATH]
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import gc
import inspect
import json
import statistics
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numba
import numpy as np
import yaml

import exudyn as exu

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cosim.orchestrator as orchestrator_module  # noqa: E402
import cosim_app.scenario as scenario_module  # noqa: E402
from contact_slaves.bekker import (BEKKER_DIAGNOSTICS, PACKED_PARAMETERS, BekkerSlave,  # noqa: E402
                                   bekker_wheel_step_into)
from contact_slaves.scm import (BODY_WHEEL, HEIGHT_LAYER, INITIAL_HEIGHT_LAYER, LAYER_PLASTIC,  # noqa: E402
                                LAYER_SHEAR_X, LAYER_SHEAR_Y, ScmSlave, scm_body_step_into)
from cosim.contract import PLANE_SIZE, WRENCH_SIZE, WheelState  # noqa: E402
from cosim.errors import SimulationError  # noqa: E402
from cosim.recorder import CsvRecorder  # noqa: E402
from cosim.slave import SlaveProxy  # noqa: E402
from cosim_app.config import parse_scenario  # noqa: E402
from cosim_app.registry import make_slave  # noqa: E402
from cosim_app.scenario import assemble_scenario, build_master, build_terrain, run_parts, run_scenario  # noqa: E402
from master.base import CURRENT  # noqa: E402

EXAMPLES = ROOT / "examples"
CASES = ("(b) MBS floor", "(c) bekker-bekker", "(d) scm-bekker", "(e) scm-scm")
WARM_UP_STEPS = 10  # replayed untimed before (f)'s timed replays
COMPONENTS = ("state read", "drive update", "slaves", "on-terrain check", "terrain commit", "loads", "observers")


# -- the scenarios -----------------------------------------------------------------------------------------
def scenario_data(example: str, end_time_s: float, floor: bool = False) -> dict:
    data = yaml.safe_load((EXAMPLES / example).read_text())
    data["simulation"]["end_time_s"] = end_time_s
    if floor:
        data["rover"]["fixed_chassis"] = True
        data["rover"]["wheel_defaults"]["contact"] = {"type": "none"}
        for wheel in data["rover"]["wheels"]:
            wheel.pop("contact", None)
    return data


def case_data(end_time_s: float) -> dict:
    return {"(b) MBS floor": scenario_data("paper_rover.yaml", end_time_s, floor=True),
            "(c) bekker-bekker": scenario_data("paper_rover.yaml", end_time_s),
            "(d) scm-bekker": scenario_data("scm_bekker.yaml", end_time_s),
            "(e) scm-scm": scenario_data("scm_scm.yaml", end_time_s)}


def parsed(data: dict):
    return parse_scenario(copy.deepcopy(data), EXAMPLES)


# -- (a) Exudyn alone ------------------------------------------------------------------------------------
def exudyn_alone_cpu_per_sim(floor_data: dict) -> float:
    """The floor's master, solved by Exudyn with the master's settings and no pre-step function."""
    scenario = parsed(floor_data)
    master = build_master(scenario, build_terrain(scenario.terrain))
    sim = scenario.simulation
    settings = master._settings(sim.t0_s, sim.communication_step_s, sim.n_steps)
    t0 = time.process_time()
    ok = master.mbs.SolveDynamic(settings, solverType=exu.DynamicSolverType.GeneralizedAlpha, showHints=False,
                                 showCausingItems=False)
    cpu = time.process_time() - t0
    master.end()
    if not ok:
        raise RuntimeError("Exudyn alone: SolveDynamic failed on the held paper rover")
    return cpu / (sim.n_steps * sim.communication_step_s)


# -- (b)-(e) through the orchestrator ----------------------------------------------------------------------
def orchestrated_cpu_per_sim(data: dict, out: Path) -> float:
    return run_scenario(parsed(data), out, progress=False)["cpu_per_sim"]


class _Timers:
    def __init__(self):
        self.seconds = dict.fromkeys(COMPONENTS, 0.0)

    def wrap(self, component: str, function):
        seconds = self.seconds

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                seconds[component] += time.perf_counter() - t0
        return timed


class _TimedObserver:
    """An observer whose on_step is timed; everything else is the wrapped observer's."""

    def __init__(self, observer, timers: _Timers):
        self._observer = observer
        self.on_step = timers.wrap("observers", observer.on_step)

    def __getattr__(self, name):
        return getattr(self._observer, name)


@contextlib.contextmanager
def orchestrator_patched(wrap_observer, prepare=lambda orchestrator: None):
    """run_parts' orchestrator, for the runs inside the block, with every observer replaced by
    wrap_observer(observer) and prepare(orchestrator) called once it is built."""
    plain = scenario_module.FixedStepOrchestrator

    class PatchedOrchestrator(plain):
        def __init__(self, *args, **kwargs):
            bound = inspect.signature(plain.__init__).bind(self, *args, **kwargs)
            bound.arguments["observers"] = [wrap_observer(o) for o in bound.arguments.get("observers", ())]
            super().__init__(*bound.args[1:], **bound.kwargs)
            prepare(self)

    scenario_module.FixedStepOrchestrator = PatchedOrchestrator
    try:
        yield
    finally:
        scenario_module.FixedStepOrchestrator = plain


class _Span:
    """Observer, last in the list and not timed: perf_counter and a copy of the component sums when step 0 and
    the last macro step N-1 are done, so that the components and the total cover the same steps 1..N-1 on the
    same clock (step 0, with the numba cache load, is left out of both)."""

    def __init__(self, n_steps: int, seconds: dict, clock=time.perf_counter):
        if n_steps < 2:
            raise ValueError(f"instrumented run: {n_steps} steps; the span from step 0 to the last needs 2 or more")
        self.every_n_steps = self.last_macro_step = n_steps - 1  # called at 0, N-1 and the final N
        self.seconds, self.clock = seconds, clock
        self.marks = {}

    def on_step(self, n, t_s, states, results, master):
        if n == 0 or n == self.last_macro_step:
            self.marks[n] = (self.clock(), dict(self.seconds))

    def close(self, error):
        pass


def span_per_step_us(start: tuple, end: tuple, steps: int) -> dict:
    """Per step microseconds of each component between two (perf_counter s, component sums s) marks, the
    total between them and the rest (total minus the components)."""
    (wall0_s, sums0), (wall1_s, sums1) = start, end
    per_step = {k: (sums1[k] - sums0[k]) / steps * 1e6 for k in sums1}
    total = (wall1_s - wall0_s) / steps * 1e6
    per_step["rest"] = total - sum(per_step.values())
    per_step["total"] = total
    return per_step


def instrumented_run(data: dict, out: Path) -> dict:
    """Per-step microseconds of each component over steps 1..N-1, their total and the rest (perf_counter)."""
    timers = _Timers()
    out.mkdir(parents=True, exist_ok=True)
    parts = assemble_scenario(parsed(data))
    master, terrain = parts.master, parts.terrain
    master.wheel_states = timers.wrap("state read", master.wheel_states)
    master._update_controls = timers.wrap("drive update", master._update_controls)  # read by advance() once
    master.apply_wrenches = timers.wrap("loads", master.apply_wrenches)
    terrain.commit = timers.wrap("terrain commit", terrain.commit)
    for proxy in parts.slaves:
        proxy.do_step = timers.wrap("slaves", proxy.do_step)  # bound by the orchestrator when run() starts
    span = _Span(parts.simulation.n_steps, timers.seconds)

    def time_on_terrain_check(orchestrator):
        orchestrator._check_on_terrain = timers.wrap("on-terrain check", orchestrator._check_on_terrain)

    with orchestrator_patched(lambda o: o if o is span else _TimedObserver(o, timers), time_on_terrain_check):
        run_parts(parts, out, progress=False, extra_observers=(span,))
    return span_per_step_us(span.marks[0], span.marks[span.last_macro_step], span.last_macro_step)


# -- (f) the kernels alone on recorded states -----------------------------------------------------------
class _StateRecorder:
    """Copies every wheel state of every step (a state is valid only until the master's next wheel_states)."""

    def __init__(self):
        self.steps = []

    def on_step(self, n, t_s, states, results, master):
        self.steps.append((t_s, [s.copy() for s in states]))

    def close(self, error):
        pass


def recorded_run(data: dict, out: Path):
    recorder = _StateRecorder()
    run_scenario(parsed(data), out, progress=False, extra_observers=(recorder,))
    return recorder.steps


def bare_kernel(proxy: SlaveProxy, state: WheelState, step_s: float) -> tuple[float, float]:
    """Seconds of cutting the slave's plane or window as the proxy does, and of the slave's compiled kernel
    alone on it: the in-place call the slave makes, into the arrays it passes (BekkerSlave's out, ScmSlave's
    _result_for arrays; its next step overwrites them). Anything else outside the timers."""
    slave = proxy.slave
    if isinstance(slave, BekkerSlave):
        step = proxy._input
        t0 = time.perf_counter()
        proxy._serve_plane(step, state)  # into the proxy's own plane, as its step does
        t1 = time.perf_counter()
        bekker_wheel_step_into(state.position_m, state.rotation, state.velocity_m_per_s,
                               state.angular_velocity_rad_per_s, step.plane.values, slave.packed, slave._out)
        return t1 - t0, time.perf_counter() - t1
    if isinstance(slave, ScmSlave):
        t0 = time.perf_counter()
        window = proxy._window(state)
        cut_s = time.perf_counter() - t0
        layers = window.layers
        heights = layers[HEIGHT_LAYER]
        _, out, deltas = slave._result_for(heights.shape)
        t1 = time.perf_counter()
        scm_body_step_into(BODY_WHEEL, state.position_m, state.rotation, state.velocity_m_per_s,
                           state.angular_velocity_rad_per_s, heights, layers[INITIAL_HEIGHT_LAYER],
                           layers[LAYER_PLASTIC], layers[LAYER_SHEAR_X], layers[LAYER_SHEAR_Y], window.i0, window.j0,
                           window.x_min_m, window.y_min_m, window.spacing_m, slave.geometry, slave.soil_values,
                           slave.model_values, step_s, out, deltas)
        return cut_s, time.perf_counter() - t1
    raise TypeError(f"no bare kernel known for {type(slave).__name__}")


def replay(data: dict, steps) -> dict:
    """Seconds per simulated second of the proxies and of the bare kernels over the recorded steps, and
    per wheel the microseconds per step of the proxy, the kernel and the cut (fresh terrain and slaves;
    committed after every step)."""
    scenario = parsed(data)
    terrain = build_terrain(scenario.terrain)
    master = build_master(scenario, terrain)
    specs = master.wheel_specs()
    master.end()
    by_id = {w.wheel_id: w for w in scenario.wheels}
    proxies = [SlaveProxy(s.wheel_id, make_slave(by_id[s.wheel_id].contact)) for s in specs]
    for proxy, spec in zip(proxies, specs):
        proxy.setup(spec, terrain)
        proxy.start(scenario.simulation.t0_s)
    h = scenario.simulation.communication_step_s
    proxy_s = dict.fromkeys((p.wheel_id for p in proxies), 0.0)
    kernel_s, cut_s = dict(proxy_s), dict(proxy_s)
    for t_s, states in steps:
        for proxy, state in zip(proxies, states):
            cut, kernel = bare_kernel(proxy, state, h)  # on the same terrain as the proxy's step
            cut_s[proxy.wheel_id] += cut
            kernel_s[proxy.wheel_id] += kernel
            t0 = time.perf_counter()
            proxy.do_step(t_s, h, state)
            proxy_s[proxy.wheel_id] += time.perf_counter() - t0
        terrain.commit()
    for proxy in proxies:
        proxy.end()
    simulated = len(steps) * h
    return {"proxy_cpu_per_sim": sum(proxy_s.values()) / simulated,
            "kernel_cpu_per_sim": sum(kernel_s.values()) / simulated,
            "per_wheel_us": {f"{p.wheel_id} ({p.kind})": tuple(seconds[p.wheel_id] / len(steps) * 1e6
                                                              for seconds in (proxy_s, kernel_s, cut_s))
                             for p in proxies}}


# -- what the floor is made of ----------------------------------------------------------------------------
PRIMITIVE_REPEATS = 7  # timeit repeats; the minimum is kept
PRIMITIVE_CALLS = 2000  # calls per timeit repeat
NEXT_SHOWN = 2  # parts named after the one holding a target


@numba.njit
def _nothing_of_3(a, b, c):
    return None


@numba.njit
def _nothing_of_6(a, b, c, d, e, f):
    return None


@numba.njit
def _nothing_of_7(a, b, c, d, e, f, g):
    return None


@numba.njit
def _nothing_of_9(a, b, c, d, e, f, g, h, i):
    return None


class _CountedObserver:
    """An observer whose on_step calls are counted; everything else is the wrapped observer's."""

    def __init__(self, observer, counts: dict):
        self._observer, self._counts = observer, counts

    def on_step(self, n, t_s, states, results, master):
        self._counts["observer calls"] += 1
        self._observer.on_step(n, t_s, states, results, master)

    def __getattr__(self, name):
        return getattr(self._observer, name)


def counting_run(data: dict, out: Path) -> dict:
    """Per macro step on average: the loads the master sets (force or torque arrays whose bytes differ from the
    step before: PlanarWheels.apply_wrenches' rule, one SetLoadParameter each), the servo gains it changes (one
    SetObjectParameter each) and the observer calls; and the scenario's record_every_steps."""
    counts = {"loads set": 0, "gain changes": 0, "observer calls": 0}
    parts = assemble_scenario(parsed(data))
    master = parts.master
    apply, update = master.apply_wrenches, master._update_controls
    servos = getattr(master, "_servos", ())
    previous = {}

    def counted_apply(wrenches):
        for k, wrench in enumerate(wrenches):
            for j, values in enumerate((wrench.force_N, wrench.torque_Nm)):
                now = values.tobytes()
                counts["loads set"] += previous.get((k, j), now) != now  # the first step is not counted
                previous[(k, j)] = now
        apply(wrenches)

    def counted_update(t_s):
        before = [drive.gain for drive in servos]
        update(t_s)
        counts["gain changes"] += sum(drive.gain != gain for drive, gain in zip(servos, before))

    master.apply_wrenches, master._update_controls = counted_apply, counted_update
    out.mkdir(parents=True, exist_ok=True)
    with orchestrator_patched(lambda o: _CountedObserver(o, counts)):
        steps = run_parts(parts, out, progress=False)["steps"]
    return {**{k: v / steps for k, v in counts.items()}, "record_every_steps": parts.simulation.record_every_steps,
            "wheels": len(master.wheel_ids)}


def per_call_us(statement: str, names: dict) -> float:
    """Microseconds per execution of ``statement`` (timeit, the minimum of PRIMITIVE_REPEATS repeats)."""
    timer = timeit.Timer(statement, globals=names)
    return min(timer.repeat(PRIMITIVE_REPEATS, PRIMITIVE_CALLS)) / PRIMITIVE_CALLS * 1e6


def exudyn_callback_us(master, sim, repeats: int) -> dict:
    """Per solver step: SolveDynamic of the master's model without a pre-step function, and what a Python
    pre-step function returning True adds (with minus without; interleaved, the minimum of each)."""
    settings = master._settings(sim.t0_s, sim.communication_step_s, sim.n_steps)
    steps = sim.n_steps * master.solver_params.substeps
    mbs = master.mbs

    def solve_s(pre_step) -> float:
        mbs.SetPreStepUserFunction(pre_step)
        t0 = time.perf_counter()
        ok = mbs.SolveDynamic(settings, solverType=exu.DynamicSolverType.GeneralizedAlpha, showHints=False,
                              showCausingItems=False)
        elapsed = time.perf_counter() - t0
        mbs.SetPreStepUserFunction(0)
        if not ok:
            raise RuntimeError("floor primitives: SolveDynamic failed on the held paper rover")
        return elapsed

    without, with_callback = [], []
    for _ in range(max(repeats, 3)):
        without.append(solve_s(0))
        with_callback.append(solve_s(lambda mbs, t: True))
    return {"exudyn alone": min(without) / steps * 1e6,
            "pre-step callback": (min(with_callback) - min(without)) / steps * 1e6}


def call_primitives_us(parts, out: Path) -> dict:
    """One call each of what a floor step is made of, with the arguments the loop passes (microseconds)."""
    master, terrain, proxies, sim = parts.master, parts.terrain, parts.slaves, parts.simulation
    for proxy, spec in zip(proxies, master.wheel_specs()):
        proxy.setup(spec, terrain)
        proxy.start(sim.t0_s)
    states = master.wheel_states(sim.t0_s)
    results = [proxy.do_step(sim.t0_s, sim.communication_step_s, s) for proxy, s in zip(proxies, states)]
    state, spec, data = states[0], master.wheel_specs()[0], master._data
    q, q_t = data.GetODE2Coordinates(CURRENT, False), data.GetODE2Coordinates_t(CURRENT, False)
    plane, packed = np.zeros(PLANE_SIZE), np.zeros(len(PACKED_PARAMETERS))
    bekker_out = np.zeros(WRENCH_SIZE + BEKKER_DIAGNOSTICS)
    drive = master._servos[0]
    names = {"data": data, "CURRENT": CURRENT, "mbs": master.mbs, "load": master.force_loads[0],
             "vector": [0.0, 0.0, 0.0], "connector": drive.connector, "gain": drive.gain,
             "process_time": time.process_time, "master": master, "states": states, "results": results,
             "planar": _nothing_of_6, "plane_into": _nothing_of_9, "bekker_into": _nothing_of_7,
             "finite": _nothing_of_3, "q": q, "q_t": q_t, "q_ref": master._q_ref, "rows": master._state_rows,
             "indices": master._wheel_indices, "y_plane": master.y_plane, "s": state, "spec": spec, "tr": terrain,
             "plane": plane, "packed": packed, "bekker_out": bekker_out, "result": results[0]}
    statements = {
        "GetODE2Coordinates": "data.GetODE2Coordinates(CURRENT, False)",
        "GetODE2Coordinates_t": "data.GetODE2Coordinates_t(CURRENT, False)",
        "SetLoadParameter": "mbs.SetLoadParameter(load, 'loadVector', vector)",
        "SetObjectParameter": "mbs.SetObjectParameter(connector, 'damping', gain)",
        "dispatch planar_states": "planar(q, q_t, q_ref, indices, y_plane, rows)",
        "dispatch contact_plane_into": ("plane_into(s.position_m, s.rotation, spec.radius_m, spec.width_m, tr.heights,"
                                        " tr.x_min_m, tr.y_min_m, tr.spacing_m, plane)"),
        "dispatch bekker_wheel_step_into": ("bekker_into(s.position_m, s.rotation, s.velocity_m_per_s, "
                                            "s.angular_velocity_rad_per_s, plane, packed, bekker_out)"),
        "dispatch finite_sum": "finite(result.wrench.force_N, result.wrench.torque_Nm, result.diagnostics)",
        "process_time": "process_time()",
        "master.observe": "master.observe()",
    }
    for statement in statements.values():  # compiles the empty functions before any timing
        eval(statement, names)
    figures = {name: per_call_us(statement, names) for name, statement in statements.items()}
    recorder = CsvRecorder(out / "row.csv", master.wheel_ids, {p.wheel_id: p.diagnostic_names for p in proxies},
                           n_steps=sys.maxsize, every_n_steps=1)
    try:
        recorder.on_step(0, sim.t0_s, states, results, master)  # the header
        figures["CSV row"] = per_call_us("on_step(1, 0.001, states, results, master)",
                                         {**names, "on_step": recorder.on_step})
    finally:
        recorder.close(None)
    return figures


def floor_primitives(floor_data: dict, out: Path, repeats: int) -> dict:
    """The irreducible primitives of one macro step on the floor model, in microseconds (see the docstring)."""
    out.mkdir(parents=True, exist_ok=True)
    parts = assemble_scenario(parsed(floor_data))
    try:
        figures = exudyn_callback_us(parts.master, parts.simulation, repeats)
        figures.update(call_primitives_us(parts, out))
    finally:
        for proxy in parts.slaves:
            proxy.end()
        parts.master.end()
    return figures


def irreducible_us(primitives: dict, counts: dict, wheels: int, kernels_us: float = 0.0,
                   plane: bool = False) -> dict:
    """Per component, the microseconds per macro step it cannot go below, from the primitives: Exudyn alone and
    the pre-step callback (the instrumented run's "rest"), the state read (two coordinate reads, one compiled
    call), per wheel the proxy's one compiled check (and plane cut) plus ``kernels_us`` for all wheels, the
    drive update (one velocity read, a SetObjectParameter per gain change), the loads that changed, and one CSV
    row and clock read every record_every_steps."""
    p = primitives
    per_wheel = p["dispatch finite_sum"] + (p["dispatch contact_plane_into"] if plane else 0.0)
    return {"rest": p["exudyn alone"] + p["pre-step callback"],
            "state read": p["GetODE2Coordinates"] + p["GetODE2Coordinates_t"] + p["dispatch planar_states"],
            "drive update": p["GetODE2Coordinates_t"] + counts["gain changes"] * p["SetObjectParameter"],
            "slaves": wheels * per_wheel + kernels_us,
            "loads": counts["loads set"] * p["SetLoadParameter"],
            "observers": (p["CSV row"] + p["process_time"]) / counts["record_every_steps"]}


def target_verdict(measured: float, limit: float, parts_us: dict, irreducible: dict, alone_us: float) -> str:
    """"met", or which component holds the target: when even the irreducible parts (their sum over
    ``alone_us``) exceed the limit, the largest of those; else the part of ``parts_us`` furthest above its
    irreducible share (components missing from ``irreducible`` have none), then the next NEXT_SHOWN above theirs."""
    if measured <= limit:
        return "met"
    bound = sum(irreducible.values()) / alone_us
    if bound > limit:
        name = max(irreducible, key=irreducible.get)
        return (f"not met: held by the irreducible work (lower bound x{bound:.2f}), most of it {name} "
                f"({irreducible[name]:.1f} us)")
    above = sorted(parts_us, key=lambda c: parts_us[c] - irreducible.get(c, 0.0), reverse=True)
    name, after = above[0], [c for c in above[1:1 + NEXT_SHOWN] if parts_us[c] > irreducible.get(c, 0.0)]
    text = f"not met: held by {name} ({parts_us[name]:.1f} us, irreducible {irreducible.get(name, 0.0):.1f} us)"
    if after:
        text += "; then " + ", ".join(f"{c} ({parts_us[c]:.1f} / {irreducible.get(c, 0.0):.1f})" for c in after)
    return text


# -- jitter: the wall time of every macro step -----------------------------------------------------------
JITTER_CASES = {"(c) bekker-bekker": "paper_rover.yaml", "(d) scm-bekker": "scm_bekker.yaml"}
STEP_LIMIT_S = 1e-3  # one 1 ms communication step: what real time at 1 kHz allows
LARGEST_SHOWN = 8


class _StepWallClock:
    """Observer, last in the list and called every step: the wall and the process CPU clock at each on_step of
    the solver's loop into preallocated arrays, and the collector's seconds (gc.callbacks, ``on_gc``) per
    period. Period n is called_s[n] - called_s[n-1]: Exudyn's integration to t_n, step n's exchange and
    observers, and whatever ran after step n-1's observers (the orchestrator's young-generation collection).
    Wall minus CPU is the time the process did not run (other processes on the cores, blocking I/O)."""

    every_n_steps = 1

    def __init__(self, n_steps: int, wall=time.perf_counter, cpu=time.process_time):
        self.n_steps, self.wall, self.cpu = n_steps, wall, cpu
        self.called_s = np.full(n_steps, np.nan)
        self.called_cpu_s = np.full(n_steps, np.nan)
        self.gc_s = np.zeros(n_steps + 1)
        self.gc_generation = np.full(n_steps + 1, -1, dtype=np.int8)  # the oldest collected; -1: none
        self.n = -1  # the last step seen; the period in progress is n + 1
        self._gc_start_s = 0.0

    def on_step(self, n, t_s, states, results, master):
        if n < self.n_steps:  # the final call comes after the solver returned: not a period of the loop
            self.called_s[n] = self.wall()
            self.called_cpu_s[n] = self.cpu()
            self.n = n

    def on_gc(self, phase, info):
        if phase == "start":
            self._gc_start_s = self.wall()
            return
        k = self.n + 1
        self.gc_s[k] += self.wall() - self._gc_start_s
        self.gc_generation[k] = max(self.gc_generation[k], info["generation"])

    def periods_s(self) -> np.ndarray:
        """Wall seconds of periods 1..n (element i is period i + 1)."""
        return np.diff(self.called_s[:self.n + 1])

    def cpu_periods_s(self) -> np.ndarray:
        return np.diff(self.called_cpu_s[:self.n + 1])

    def close(self, error):
        pass


class _PeriodTimedObserver:
    """An observer whose on_step seconds are added to seconds[n]; everything else is the wrapped observer's."""

    def __init__(self, observer, seconds: np.ndarray):
        self._observer, self._seconds = observer, seconds

    def on_step(self, n, t_s, states, results, master):
        t0 = time.perf_counter()
        try:
            self._observer.on_step(n, t_s, states, results, master)
        finally:
            self._seconds[n] += time.perf_counter() - t0

    def __getattr__(self, name):
        return getattr(self._observer, name)


def percentiles_us(periods_s: np.ndarray, limit_s: float = STEP_LIMIT_S) -> dict:
    """p50, p99, p99.9 (numpy's linear interpolation) and max in us, and how many periods exceed limit_s."""
    if periods_s.size == 0:
        raise ValueError("jitter: no macro step period measured (the run stopped before its second step)")
    p50, p99, p999 = np.percentile(periods_s, (50.0, 99.0, 99.9)) * 1e6
    return {"p50_us": float(p50), "p99_us": float(p99), "p99.9_us": float(p999),
            "max_us": float(periods_s.max() * 1e6), "above_limit": int(np.count_nonzero(periods_s > limit_s))}


def largest_steps(periods_s: np.ndarray, count: int) -> np.ndarray:
    """Step numbers of the count longest periods, longest first (ties: the earlier step first)."""
    return np.argsort(-periods_s, kind="stable")[:count] + 1


def above_limit_causes(periods_s: np.ndarray, cpu_periods_s: np.ndarray, gc_s: np.ndarray,
                       observers_s: np.ndarray, limit_s: float = STEP_LIMIT_S) -> dict:
    """Of the steps above limit_s (wall): how many also spent more than limit_s of CPU, had a collection, or
    had observers taking more than half the limit (gc_s, observers_s indexed by step number)."""
    steps = np.flatnonzero(periods_s > limit_s) + 1
    return {"steps": int(steps.size), "cpu_above_limit": int(np.count_nonzero(cpu_periods_s[steps - 1] > limit_s)),
            "with_collection": int(np.count_nonzero(gc_s[steps] > 0)),
            "observers_above_half_limit": int(np.count_nonzero(observers_s[steps] > limit_s / 2))}


@contextlib.contextmanager
def python_default_collector():
    """For the runs inside: the orchestrator leaves Python's collector alone (its pause replaced by a null
    context, its between-steps collection pushed to never but step 0, as n % sys.maxsize == 0 only there)."""
    saved = orchestrator_module.garbage_collected_between_steps, orchestrator_module.GC_EVERY_STEPS
    orchestrator_module.garbage_collected_between_steps = contextlib.nullcontext
    orchestrator_module.GC_EVERY_STEPS = sys.maxsize
    try:
        yield
    finally:
        orchestrator_module.garbage_collected_between_steps, orchestrator_module.GC_EVERY_STEPS = saved


COLLECTORS = {"collector paused (orchestrator)": contextlib.nullcontext,
              "Python's default collector": python_default_collector}


def jitter_run(data: dict, out: Path, collector) -> dict:
    """One run with every period's wall and CPU time recorded; its figures, collector runs and largest steps."""
    scenario = parsed(data)
    clock = _StepWallClock(scenario.simulation.n_steps)
    observer_s = {}

    def timed(observer):
        if observer is clock:
            return observer
        seconds = observer_s.setdefault(type(observer).__name__, np.zeros(scenario.simulation.n_steps + 1))
        return _PeriodTimedObserver(observer, seconds)

    stopped = None
    gc.callbacks.append(clock.on_gc)
    try:
        with collector(), orchestrator_patched(timed):
            run_scenario(scenario, out, progress=False, extra_observers=(clock,))
    except SimulationError as exc:  # e.g. the rover left the terrain: measured over the steps it did
        stopped = str(exc)
    finally:
        gc.callbacks.remove(clock.on_gc)
    return jitter_figures(clock, observer_s, scenario.simulation.communication_step_s, stopped)


def jitter_figures(clock: _StepWallClock, observer_s: dict, step_s: float, stopped: str | None) -> dict:
    periods, cpu_periods = clock.periods_s(), clock.cpu_periods_s()
    in_loop = slice(1, clock.n + 1)  # the periods measured; index 0 is the set-up before step 0
    gc_s, generations = clock.gc_s[in_loop], clock.gc_generation[in_loop]
    all_observers_s = sum(observer_s.values(), np.zeros_like(clock.gc_s))
    return {"steps": int(periods.size), "simulated_s": periods.size * step_s, "stopped": stopped,
            "wall": percentiles_us(periods), "cpu": percentiles_us(cpu_periods),
            "collections": {f"gen {g}": int(np.count_nonzero(generations == g)) for g in range(3)},
            "collector_ms": float(gc_s.sum() * 1e3), "largest_collection_us": float(gc_s.max(initial=0.0) * 1e6),
            "above_limit": above_limit_causes(periods, cpu_periods, clock.gc_s, all_observers_s),
            "largest": [_step_detail(int(n), periods, cpu_periods, clock, observer_s)
                        for n in largest_steps(periods, LARGEST_SHOWN)]}


def _step_detail(n: int, periods: np.ndarray, cpu_periods: np.ndarray, clock: _StepWallClock,
                 observer_s: dict) -> dict:
    by_observer = {name: float(seconds[n]) for name, seconds in observer_s.items() if seconds[n] > 0}
    return {"step": n, "wall_us": float(periods[n - 1] * 1e6), "cpu_us": float(cpu_periods[n - 1] * 1e6),
            "collector_us": float(clock.gc_s[n] * 1e6), "collector_generation": int(clock.gc_generation[n]),
            "observers_us": sum(by_observer.values()) * 1e6,
            "largest_observer": max(by_observer, key=by_observer.get, default=None)}


def jitter_runs(args, tmp: Path) -> dict:
    """Every case run with each collector policy, one after the other."""
    results = {}
    for case, example in JITTER_CASES.items():
        data = scenario_data(example, args.jitter_time)
        results[case] = {policy: jitter_run(data, tmp / "jitter", collector)
                         for policy, collector in COLLECTORS.items()}
    return results


def _percentile_text(f: dict) -> str:
    return (f"p50 {f['p50_us']:7.1f} p99 {f['p99_us']:7.1f} p99.9 {f['p99.9_us']:8.1f} max {f['max_us']:8.1f} "
            f">1 ms {f['above_limit']:5d}")


def print_jitter(jitter: dict, args) -> None:
    print(f"jitter: every macro step over {args.jitter_time:g} s simulated (1 ms steps), us per period between "
          f"consecutive observer calls (Exudyn + exchange + observers); wall, and the process's CPU")
    for case, policies in jitter.items():
        for policy, f in policies.items():
            print(f"  {case} {policy}, {f['steps']} steps ({f['simulated_s']:g} s)")
            print(f"      wall {_percentile_text(f['wall'])}")
            print(f"      cpu  {_percentile_text(f['cpu'])}")
            if f["stopped"]:
                print(f"      stopped: {f['stopped']}")
            above = f["above_limit"]
            print(f"      collector in the loop: {', '.join(f'{k} x{v}' for k, v in f['collections'].items())}, "
                  f"{f['collector_ms']:.2f} ms in all, largest {f['largest_collection_us']:.0f} us; of the "
                  f"{above['steps']} steps above 1 ms wall: {above['cpu_above_limit']} above 1 ms CPU, "
                  f"{above['with_collection']} with a collection, {above['observers_above_half_limit']} with "
                  f"observers above 0.5 ms")
            print("      largest (step: wall/cpu us, collector us, observers us): " + ", ".join(
                f"{d['step']}: {d['wall_us']:.0f}/{d['cpu_us']:.0f}, {d['collector_us']:.0f}, {d['observers_us']:.0f}"
                f"{' ' + d['largest_observer'] if d['observers_us'] >= 100 else ''}" for d in f["largest"]))


# -- the run ---------------------------------------------------------------------------------------------
def median_runs(args, cases: dict, tmp: Path) -> dict:
    runs = {"(a) exudyn alone": [], **{name: [] for name in cases}}
    for i in range(args.repeats):  # interleaved: machine noise hits every case alike
        runs["(a) exudyn alone"].append(exudyn_alone_cpu_per_sim(cases["(b) MBS floor"]))
        for name, data in cases.items():
            runs[name].append(orchestrated_cpu_per_sim(data, tmp / f"run{i}"))
    return runs


def kernel_runs(args, tmp: Path) -> dict:
    record_time = min(args.end_time, args.record_time)
    sources = {"(f) bekker-bekker kernels": scenario_data("paper_rover.yaml", record_time),
               "(f) scm-scm kernels": scenario_data("scm_scm.yaml", record_time)}
    recorded = {name: recorded_run(data, tmp / "recorded") for name, data in sources.items()}
    # warm-up: the first steps replayed untimed, so that a first call in this process (a kernel's cache load,
    # about 20 ms) lands outside the timers
    for name, data in sources.items():
        replay(data, recorded[name][:WARM_UP_STEPS])
    replays = {name: [] for name in sources}
    for _ in range(args.repeats):
        for name, data in sources.items():
            replays[name].append(replay(data, recorded[name]))
    return replays


def print_table(runs: dict, replays: dict, components: dict, args) -> dict:
    medians = {name: statistics.median(values) for name, values in runs.items()}
    alone = medians["(a) exudyn alone"]
    print(f"paper rover, 1 ms steps, {args.end_time:g} s simulated per run, median of {args.repeats} "
          f"(interleaved); cpu/sim and ratio to (a)")
    for name, value in medians.items():
        print(f"  {name:<34} cpu/sim {value:8.4f}   x{value / alone:6.2f}   "
              f"(runs: {', '.join(f'{r:.4f}' for r in runs[name])})")
    kernels = {}
    for name, results in replays.items():
        proxy = statistics.median(r["proxy_cpu_per_sim"] for r in results)
        kernel = statistics.median(r["kernel_cpu_per_sim"] for r in results)
        per_wheel = {w: tuple(statistics.median(r["per_wheel_us"][w][k] for r in results) for k in range(3))
                     for w in results[0]["per_wheel_us"]}
        kernels[name] = {"proxy_cpu_per_sim": proxy, "kernel_cpu_per_sim": kernel, "per_wheel_us": per_wheel}
        print(f"  {name + ', proxies':<34} cpu/sim {proxy:8.4f}   x{proxy / alone:6.2f}")
        print(f"  {name + ', bare':<34} cpu/sim {kernel:8.4f}   x{kernel / alone:6.2f}")
        for wheel, (p_us, k_us, cut_us) in per_wheel.items():
            print(f"      {wheel:<20} proxy step {p_us:7.1f} us, bare kernel {k_us:7.1f} us, "
                  f"proxy/kernel x{p_us / k_us:.2f} (the cut alone {cut_us:.1f} us)")
    print(f"(f) replays {min(args.end_time, args.record_time):g} s of recorded wheel states")
    print("per-step components (us, perf_counter, steps 1..N-1), instrumented run (timers add their own cost; "
          "rest = Exudyn, pre-step callback, orchestrator):")
    columns = (*COMPONENTS, "rest", "total")
    print(f"  {'':<20}" + "".join(f"{c:>17}" for c in columns))
    for name, per_step in components.items():
        print(f"  {name:<20}" + "".join(f"{per_step[c]:17.1f}" for c in columns))
    return {"end_time_s": args.end_time, "repeats": args.repeats, "runs": runs, "medians": medians,
            "ratios_to_exudyn_alone": {k: v / alone for k, v in medians.items()},
            "kernels": kernels, "components_us_per_step": components}


COUNTED_CASES = ("(b) MBS floor", "(c) bekker-bekker", "(e) scm-scm")
TARGETS = {"(b) MBS floor": 2.0, "(c) bekker-bekker": 3.0, "(e) scm-scm": 12.0}  # x (a)
SCM_PROXY_TARGET = 1.2  # the per-wheel SCM proxy step over its compiled kernel alone
KERNELS_OF = {"(c) bekker-bekker": "(f) bekker-bekker kernels", "(e) scm-scm": "(f) scm-scm kernels"}


def floor_and_targets(results: dict, primitives: dict, counts: dict) -> dict:
    """The floor's lower bound and every target's verdict from this run's figures."""
    alone_us = primitives["exudyn alone"]
    bounds, verdicts = {}, {}
    for case, limit in TARGETS.items():
        kernels = results["kernels"].get(KERNELS_OF.get(case), {"per_wheel_us": {}})["per_wheel_us"]
        bounds[case] = irreducible_us(primitives, counts[case], counts[case]["wheels"],
                                      sum(k_us for _, k_us, _ in kernels.values()), plane=case == "(c) bekker-bekker")
        parts = {k: v for k, v in results["components_us_per_step"][case].items() if k != "total"}
        measured = results["ratios_to_exudyn_alone"][case]
        verdicts[f"{case} <= {limit:g} x (a)"] = (measured, target_verdict(measured, limit, parts, bounds[case],
                                                                            alone_us))
    for wheel, (p_us, k_us, cut_us) in results["kernels"]["(f) scm-scm kernels"]["per_wheel_us"].items():
        parts = {"kernel": k_us, "window cut": cut_us, "the proxy's checks and staging, the slave's slip":
                 p_us - k_us - cut_us}
        verdicts[f"SCM proxy {wheel} <= {SCM_PROXY_TARGET:g} x kernel"] = (
            p_us / k_us, target_verdict(p_us / k_us, SCM_PROXY_TARGET, parts, {"kernel": k_us}, k_us))
    floor = results["components_us_per_step"]["(b) MBS floor"]
    return {"primitives_us": primitives, "counts_per_step": counts, "irreducible_us_per_step": bounds,
            "floor_lower_bound_ratio": sum(bounds["(b) MBS floor"].values()) / alone_us,
            "floor_instrumented_ratio": floor["total"] / alone_us, "targets": verdicts}


def print_floor_and_targets(figures: dict, results: dict) -> None:
    p, counts = figures["primitives_us"], figures["counts_per_step"]
    print(f"what the floor is made of (floor model; us per call, timeit min of {PRIMITIVE_REPEATS} x "
          f"{PRIMITIVE_CALLS}; Exudyn per solver step, min of the solves with and without a pre-step function):")
    print("  " + ", ".join(f"{name} {value:.2f}" for name, value in p.items()))
    for case, c in counts.items():
        print(f"  {case:<20} per step: loads set {c['loads set']:.2f}, servo gain changes {c['gain changes']:.2f}, "
              f"observer calls {c['observer calls']:.2f} (a row every {c['record_every_steps']} steps)")
    bound = figures["irreducible_us_per_step"]["(b) MBS floor"]
    print("  floor lower bound (us per step): " + " + ".join(f"{k} {v:.2f}" for k, v in bound.items())
          + f" = {sum(bound.values()):.1f}: x{figures['floor_lower_bound_ratio']:.2f} of (a); measured floor "
          f"x{results['ratios_to_exudyn_alone']['(b) MBS floor']:.2f} (cpu/sim medians), "
          f"x{figures['floor_instrumented_ratio']:.2f} (instrumented total over Exudyn alone)")
    print("targets, this run:")
    for target, (measured, verdict) in figures["targets"].items():
        print(f"  {target:<45} x{measured:6.2f}   {verdict}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--end-time", type=float, default=4.0, help="simulated seconds per run")
    parser.add_argument("--record-time", type=float, default=1.0,
                        help="simulated seconds of recorded wheel states for (f)")
    parser.add_argument("--jitter-time", type=float, default=60.0,
                        help="simulated seconds of the jitter runs of (c) and (d); 0 skips them")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args(argv)
    cases = case_data(args.end_time)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for data in case_data(0.02).values():  # warm-up: numba compilation / cache load
            orchestrated_cpu_per_sim(data, tmp / "warm")
        runs = median_runs(args, cases, tmp)
        replays = kernel_runs(args, tmp)
        components = {name: instrumented_run(data, tmp / "instrumented") for name, data in cases.items()}
        short = case_data(min(args.end_time, args.record_time))
        counts = {name: counting_run(short[name], tmp / "counted") for name in COUNTED_CASES}
        primitives = floor_primitives(cases["(b) MBS floor"], tmp / "primitives", args.repeats)
        jitter = jitter_runs(args, tmp) if args.jitter_time > 0 else None
    results = print_table(runs, replays, components, args)
    results["floor"] = floor_and_targets(results, primitives, counts)
    print_floor_and_targets(results["floor"], results)
    if jitter is not None:
        print_jitter(jitter, args)
        results["jitter"] = {"simulated_s": args.jitter_time, "cases": jitter}
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
