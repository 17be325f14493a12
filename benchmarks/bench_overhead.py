"""The per-step exchange overhead of the co-simulation loop, against Exudyn alone (issue 11, item 1).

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
      staging; the terrain committed between steps, not timed) and through the bare compiled kernel
      (bekker_wheel_step / scm_body_step on the proxy's plane / window, cut outside the timer), summed
      over the wheels; timed with perf_counter around each call.
Cases (a)-(e) are interleaved per repeat and medians over ``--repeats`` are printed; a warm-up run of each
comes first (numba compilation / cache load).
Per-step components of (b)-(e), from a separate instrumented run: perf_counter timers wrapped around
master.wheel_states (state read), every proxy.do_step (slaves), the orchestrator's on-terrain check,
terrain.commit, master.apply_wrenches (loads) and every observer's on_step (observers); "rest" is the
instrumented run's cpu per step minus their sum (Exudyn's integration, the pre-step callback, the
orchestrator's own code). The timers add their own cost (about 0.1-0.2 us per wrapped call), so the
instrumented total is above the un-instrumented one.
Usage: python benchmarks/bench_overhead.py [--repeats N] [--end-time S] [--record-time S] [--json PATH]
"""
from __future__ import annotations

import argparse
import copy
import inspect
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

import exudyn as exu

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cosim_app.scenario as scenario_module  # noqa: E402
from contact_slaves.bekker import BekkerSlave, bekker_wheel_step  # noqa: E402
from contact_slaves.scm import (BODY_WHEEL, HEIGHT_LAYER, INITIAL_HEIGHT_LAYER, LAYER_PLASTIC,  # noqa: E402
                                LAYER_SHEAR_X, LAYER_SHEAR_Y, ScmSlave, scm_body_step)
from cosim.contract import WheelState  # noqa: E402
from cosim.slave import SlaveProxy  # noqa: E402
from cosim_app.config import parse_scenario  # noqa: E402
from cosim_app.registry import make_slave  # noqa: E402
from cosim_app.scenario import assemble_scenario, build_master, build_terrain, run_parts, run_scenario  # noqa: E402

EXAMPLES = ROOT / "examples"
CASES = ("(b) MBS floor", "(c) bekker-bekker", "(d) scm-bekker", "(e) scm-scm")
COMPONENTS = ("state read", "slaves", "on-terrain check", "terrain commit", "loads", "observers")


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


def instrumented_run(data: dict, out: Path) -> dict:
    """Per-step microseconds of each component, the instrumented cpu per step and the rest."""
    timers = _Timers()
    out.mkdir(parents=True, exist_ok=True)
    parts = assemble_scenario(parsed(data))
    master, terrain = parts.master, parts.terrain
    master.wheel_states = timers.wrap("state read", master.wheel_states)
    master.apply_wrenches = timers.wrap("loads", master.apply_wrenches)
    terrain.commit = timers.wrap("terrain commit", terrain.commit)
    for proxy in parts.slaves:
        proxy.do_step = timers.wrap("slaves", proxy.do_step)
    plain = scenario_module.FixedStepOrchestrator

    class TimedOrchestrator(plain):
        def __init__(self, *args, **kwargs):
            bound = inspect.signature(plain.__init__).bind(self, *args, **kwargs)
            bound.arguments["observers"] = [_TimedObserver(o, timers) for o in bound.arguments.get("observers", ())]
            super().__init__(*bound.args[1:], **bound.kwargs)
            if hasattr(self, "_check_on_terrain"):
                self._check_on_terrain = timers.wrap("on-terrain check", self._check_on_terrain)

    scenario_module.FixedStepOrchestrator = TimedOrchestrator
    try:
        summary = run_parts(parts, out, progress=False)
    finally:
        scenario_module.FixedStepOrchestrator = plain
    steps = summary["steps"]
    per_step = {k: v / steps * 1e6 for k, v in timers.seconds.items()}
    total = summary["cpu_per_sim"] * data["simulation"]["communication_step_s"] * 1e6
    per_step["rest"] = total - sum(per_step.values())
    per_step["total"] = total
    return per_step


# -- (f) the kernels alone on recorded states -----------------------------------------------------------
class _StateRecorder:
    """Copies every wheel state of every step (the orchestrator may reuse its arrays)."""

    def __init__(self):
        self.steps = []

    def on_step(self, n, t_s, states, results, master):
        self.steps.append((t_s, [WheelState(s.wheel_id, s.time_s, np.array(s.position_m), np.array(s.rotation),
                                            np.array(s.velocity_m_per_s), np.array(s.angular_velocity_rad_per_s))
                                 for s in states]))

    def close(self, error):
        pass


def recorded_run(data: dict, out: Path):
    recorder = _StateRecorder()
    run_scenario(parsed(data), out, progress=False, extra_observers=(recorder,))
    return recorder.steps


def bare_kernel(proxy: SlaveProxy, state: WheelState, step_s: float) -> float:
    """Seconds of the slave's compiled kernel alone on the proxy's plane or window (cut outside the timer)."""
    slave = proxy.slave
    if isinstance(slave, BekkerSlave):
        plane = proxy._plane(state).values
        t0 = time.perf_counter()
        bekker_wheel_step(state.position_m, state.rotation, state.velocity_m_per_s,
                          state.angular_velocity_rad_per_s, plane, slave.packed)
        return time.perf_counter() - t0
    if isinstance(slave, ScmSlave):
        window = proxy._window(state)
        layers = window.layers
        t0 = time.perf_counter()
        scm_body_step(BODY_WHEEL, state.position_m, state.rotation, state.velocity_m_per_s,
                      state.angular_velocity_rad_per_s, layers[HEIGHT_LAYER], layers[INITIAL_HEIGHT_LAYER],
                      layers[LAYER_PLASTIC], layers[LAYER_SHEAR_X], layers[LAYER_SHEAR_Y], window.i0, window.j0,
                      window.x_min_m, window.y_min_m, window.spacing_m, slave.geometry, slave.soil_values,
                      slave.model_values, step_s)
        return time.perf_counter() - t0
    raise TypeError(f"no bare kernel known for {type(slave).__name__}")


def replay(data: dict, steps) -> dict:
    """Seconds per simulated second of the proxies and of the bare kernels over the recorded steps, and
    per wheel the microseconds per step of both (fresh terrain and slaves; committed after every step)."""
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
    kernel_s = dict(proxy_s)
    for t_s, states in steps:
        for proxy, state in zip(proxies, states):
            kernel_s[proxy.wheel_id] += bare_kernel(proxy, state, h)  # on the same terrain as the proxy's step
            t0 = time.perf_counter()
            proxy.do_step(t_s, h, state)
            proxy_s[proxy.wheel_id] += time.perf_counter() - t0
        terrain.commit()
    for proxy in proxies:
        proxy.end()
    simulated = len(steps) * h
    return {"proxy_cpu_per_sim": sum(proxy_s.values()) / simulated,
            "kernel_cpu_per_sim": sum(kernel_s.values()) / simulated,
            "per_wheel_us": {f"{p.wheel_id} ({p.kind})": (proxy_s[p.wheel_id] / len(steps) * 1e6,
                                                         kernel_s[p.wheel_id] / len(steps) * 1e6)
                             for p in proxies}}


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
        per_wheel = {w: tuple(statistics.median(r["per_wheel_us"][w][k] for r in results) for k in (0, 1))
                     for w in results[0]["per_wheel_us"]}
        kernels[name] = {"proxy_cpu_per_sim": proxy, "kernel_cpu_per_sim": kernel, "per_wheel_us": per_wheel}
        print(f"  {name + ', proxies':<34} cpu/sim {proxy:8.4f}   x{proxy / alone:6.2f}")
        print(f"  {name + ', bare':<34} cpu/sim {kernel:8.4f}   x{kernel / alone:6.2f}")
        for wheel, (p_us, k_us) in per_wheel.items():
            print(f"      {wheel:<20} proxy step {p_us:7.1f} us, bare kernel {k_us:7.1f} us, "
                  f"proxy/kernel x{p_us / k_us:.2f}")
    print(f"(f) replays {min(args.end_time, args.record_time):g} s of recorded wheel states")
    print("per-step components (us), instrumented run (timers add their own cost; rest = Exudyn, "
          "pre-step callback, orchestrator):")
    columns = (*COMPONENTS, "rest", "total")
    print(f"  {'':<20}" + "".join(f"{c:>17}" for c in columns))
    for name, per_step in components.items():
        print(f"  {name:<20}" + "".join(f"{per_step[c]:17.1f}" for c in columns))
    return {"end_time_s": args.end_time, "repeats": args.repeats, "runs": runs, "medians": medians,
            "ratios_to_exudyn_alone": {k: v / alone for k, v in medians.items()},
            "kernels": kernels, "components_us_per_step": components}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--end-time", type=float, default=4.0, help="simulated seconds per run")
    parser.add_argument("--record-time", type=float, default=1.0,
                        help="simulated seconds of recorded wheel states for (f)")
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
    results = print_table(runs, replays, components, args)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
