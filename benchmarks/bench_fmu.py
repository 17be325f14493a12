"""One FMU wheel's adapter step against the bare fmpy calls of the same FMU (target: <= 2x).

For the penalty contact FMU (FMI 2.0) and the Bekker contact FMU (FMI 3.0), both built from fmus/, on a wheel
rolling and sinking along a flat terrain, in one process, interleaved blocks of --block steps, medians of
--repeats blocks, microseconds per wheel and step:
  * fmpy public: fmpy's setReal/doStep/getReal (FMI 3.0: setFloat64/doStep/getFloat64; getBoolean where
    Booleans are mapped) with the value references and the values the adapter sends (recorded from it);
  * fmpy fmi2*/fmi3*: fmpy's wrappers of the C functions on preallocated ctypes arrays (the "bare" of the issue);
  * C calls: the FMU's C functions through ctypes without argument conversion, every argument a ctypes
    object (no fmpy Python layer; the floor of a Python adapter, which the adapter's exchange is);
  * adapter: FmuSlave.do_step on the StepInput the proxy builds (state and plane -> inputs, exchange, outputs
    -> wrench and diagnostics, checks), and the same through its SlaveProxy (+ contact plane, result checks);
printed as ratios to both fmpy ways (the target: adapter <= 2 x fmpy fmi2*/fmi3*, the issue's bare); and, for
the paper rover over --sim-time s (0: skipped), cpu/sim with the FMU slaves against the native slaves.
``--tree DIR`` times another checkout's adapter (contract v2 and cosim_app/, e.g. revision 49f0db9,
exported with ``git archive REV``) with this same harness.
Usage: python benchmarks/bench_fmu.py [--repeats 15] [--block 2000] [--sim-time 10] [--tree DIR]
"""
from __future__ import annotations

import argparse
import copy
import gc
import statistics
import sys
import tempfile
import time
from ctypes import CFUNCTYPE, c_double, c_int, c_size_t, c_uint32, c_void_p, cast, pointer
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parents[1]


STEP_S = 1e-3
CASES = {"penalty_contact (FMI 2.0)": ("penalty_fmu.yaml", "penalty_contact", "penalty"),
         "bekker_contact (FMI 3.0)": ("bekker_fmu3.yaml", "bekker_contact", "bekker")}


def rolling_states(count):
    """A wheel rolling forward at 0.1 m/s, spinning at 0.9 rad/s, its centre 10-25 mm below the rim on flat
    ground: every step in loaded contact."""
    from cosim.contract import WheelState

    states = []
    for n in range(count):
        spin = 0.9 * n * STEP_S
        rotation = np.array([[np.cos(spin), 0.0, np.sin(spin)], [0.0, 1.0, 0.0], [-np.sin(spin), 0.0, np.cos(spin)]])
        centre = np.array([1.0 + 0.1 * n * STEP_S, 0.0, 0.11 - 0.015 * (n % 50) / 50])
        states.append(WheelState("w", n * STEP_S, centre, rotation, np.array([0.1, 0.0, -0.001]),
                                 np.array([0.0, 0.9, 0.0])))
    return states


class StepTimers:
    """The five ways of stepping one FMU instance, each timed over a block of rolling states."""

    def __init__(self, config, states):
        from cosim.contract import WheelSpec
        from cosim.fmu import FmuSlave
        from cosim.slave import SlaveProxy
        from cosim.terrain import flat_terrain

        self.proxy = SlaveProxy("w", FmuSlave(config))
        self.proxy.setup(WheelSpec("w", 0.125, 0.125, 2.0, 12, 0.01, 25.0, 1.62),
                         flat_terrain((0.0, 4.0), (-0.2, 0.2), 0.01))
        self.proxy.start(0.0)
        self.slave, self.fmu = self.proxy.slave, self.proxy.slave.fmu
        self.fmi2 = self.slave.description.fmiVersion.startswith("2")
        self.states, self.n = states, 0
        self._references(config)
        self.steps, self.inputs = self._recorded_steps()

    def _references(self, config):
        refs = {v.name: v.valueReference for v in self.slave.description.modelVariables}
        soil_inputs = [s.variable for s in config.soil if s.causality == "input"]
        diagnostics = [n for _, n in config.diagnostics] + list(config.record)
        self.vr_in = [refs[n] for m in config.inputs for n in m.variables] + [refs[n] for n in soil_inputs]
        self.vr_out = [refs[n] for m in config.outputs for n in m.variables] + \
                      [refs[n] for n in diagnostics if n not in config.booleans]
        self.vr_bool = [refs[n] for n in diagnostics if n in config.booleans]

    def _recorded_steps(self):
        """The StepInputs the proxy hands the slave (copies: it reuses its own) and the input values the adapter
        sends (its ctypes input buffer after the step), per state."""
        from cosim.contract import ContactPlane

        steps, original = [], self.slave.do_step

        def capture(step):
            steps.append(copy.copy(step))
            steps[-1].plane = None if step.plane is None else ContactPlane(step.plane.values.copy())
            return original(step)
        self.slave.do_step = capture
        inputs = []
        for state in self.states:
            self.proxy.do_step(self._next_time(), STEP_S, state)
            inputs.append(list(self.slave._in_values))
        del self.slave.do_step
        return steps, inputs

    def _next_time(self):
        self.n += 1
        return self.n * STEP_S

    def _timed(self, step):
        gc.collect()
        n0 = self.n
        start = time.process_time()
        for k, item in enumerate(self.items):
            step((n0 + k) * STEP_S, item)
        elapsed = time.process_time() - start
        self.n = n0 + len(self.items)
        return elapsed / len(self.items) * 1e6

    def fmpy_public(self):
        fmu, vr_in, vr_out, vr_bool = self.fmu, self.vr_in, self.vr_out, self.vr_bool
        set_values, get_values = (fmu.setReal, fmu.getReal) if self.fmi2 else (fmu.setFloat64, fmu.getFloat64)
        self.items = self.inputs

        def step(t_s, values):
            set_values(vr_in, values)
            fmu.doStep(t_s, STEP_S)
            get_values(vr_out)
            if vr_bool:
                fmu.getBoolean(vr_bool)
        return self._timed(step)

    def fmpy_wrappers(self):
        return self._ctypes_calls(lambda name: getattr(self.fmu, name), int, float)

    def c_calls(self):
        """The C functions without ctypes' argument conversion, every argument a ctypes object of its C type."""
        def raw(name):
            return CFUNCTYPE(c_int)(cast(getattr(self.fmu.dll, name), c_void_p).value)
        return self._ctypes_calls(raw, c_size_t, c_double)

    def _ctypes_calls(self, function, size, real):
        """set/doStep/get on preallocated ctypes arrays: fmpy's fmi2*/fmi3* wrappers (Python sizes and times)
        or the bare C functions (ctypes sizes and times)."""
        component = self.fmu.component if size is int else c_void_p(self.fmu.component)
        n_in, n_out, n_bool = (size(len(v)) for v in (self.vr_in, self.vr_out, self.vr_bool))
        vr_in, vr_out, vr_bool = ((c_uint32 * len(v))(*v) for v in (self.vr_in, self.vr_out, self.vr_bool))
        out, h, booleans = (c_double * len(self.vr_out))(), real(STEP_S), len(self.vr_bool) > 0
        self.items = [(c_double * len(self.vr_in))(*values) for values in self.inputs]
        if self.fmi2:
            from fmpy.fmi2 import fmi2Boolean

            set_real, do_step, get_real, get_bool = (function(f"fmi2{name}") for name in
                                                     ("SetReal", "DoStep", "GetReal", "GetBoolean"))
            bool_values, no_set_prior = (fmi2Boolean * len(self.vr_bool))(), fmi2Boolean(1)

            def step(t_s, values):
                set_real(component, vr_in, n_in, values)
                do_step(component, real(t_s), h, no_set_prior)
                get_real(component, vr_out, n_out, out)
                if booleans:
                    get_bool(component, vr_bool, n_bool, bool_values)
        else:
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64

            set_float, do_step, get_float, get_bool = (function(f"fmi3{name}") for name in
                                                       ("SetFloat64", "DoStep", "GetFloat64", "GetBoolean"))
            bool_values, no_set_prior = (fmi3Boolean * len(self.vr_bool))(), fmi3Boolean(True)
            flags, last = [pointer(fmi3Boolean()) for _ in range(3)], pointer(fmi3Float64())

            def step(t_s, values):
                set_float(component, vr_in, n_in, values, n_in)
                do_step(component, real(t_s), h, no_set_prior, flags[0], flags[1], flags[2], last)
                get_float(component, vr_out, n_out, out, n_out)
                if booleans:
                    get_bool(component, vr_bool, n_bool, bool_values, n_bool)
        return self._timed(step)

    def adapter(self):
        do_step = self.slave.do_step
        self.items = self.steps

        def step(t_s, step_input):
            step_input.t_s = t_s
            do_step(step_input)
        return self._timed(step)

    def adapter_proxy(self):
        do_step = self.proxy.do_step
        self.items = self.states

        def step(t_s, state):
            do_step(t_s, STEP_S, state)
        return self._timed(step)

    def end(self):
        self.proxy.end()


WAYS = {"fmpy public": StepTimers.fmpy_public, "fmpy fmi2*/fmi3*": StepTimers.fmpy_wrappers,
        "C calls": StepTimers.c_calls, "adapter": StepTimers.adapter, "adapter + proxy": StepTimers.adapter_proxy}


def step_costs(config, repeats, block):
    """Median microseconds per step of every way, its blocks interleaved with the others'."""
    timers = StepTimers(config, rolling_states(block))
    samples = {name: [] for name in WAYS}
    try:
        for _ in range(repeats):
            for name, way in WAYS.items():
                samples[name].append(way(timers))
    finally:
        timers.end()
    return {name: statistics.median(values) for name, values in samples.items()}


def report(label, costs):
    public, wrappers = costs["fmpy public"], costs["fmpy fmi2*/fmi3*"]
    print(f"{label}: us per wheel and step (medians)")
    for name, us in costs.items():
        print(f"  {name:18s} {us:7.1f} us   x{us / public:5.2f} of fmpy public   x{us / wrappers:5.2f} of fmpy "
              f"fmi2*/fmi3*")
    verdict = "met" if costs["adapter"] <= 2.0 * wrappers else "NOT met"
    print(f"  target adapter <= 2 x the bare fmpy fmi2*/fmi3* calls: {verdict}; the adapter's own work "
          f"beyond the C calls {costs['adapter'] - costs['C calls']:.1f} us, the proxy's (plane, checks) "
          f"{costs['adapter + proxy'] - costs['adapter']:.1f} us")


def rover_cpu_per_sim(data, native_type, repeats, sim_time_s, out, root):
    from cosim_app.config import parse_scenario
    from cosim_app.scenario import run_scenario

    data = copy.deepcopy(data)
    data["simulation"]["end_time_s"] = sim_time_s
    native = copy.deepcopy(data)
    native["rover"]["wheel_defaults"]["contact"] = {"type": native_type}
    ratios = {"fmu": [], "native": []}
    for i in range(repeats):
        for kind, d in (("fmu", data), ("native", native)):
            s = parse_scenario(copy.deepcopy(d), root / "examples" / "fmu")
            ratios[kind].append(run_scenario(s, out / f"{kind}{i}", progress=False)["cpu_per_sim"])
    f, n = statistics.median(ratios["fmu"]), statistics.median(ratios["native"])
    print(f"  paper rover, both wheels, {sim_time_s:g} s: cpu/sim FMU {f:.4f}, native {n:.4f}; difference per "
          f"wheel and step {(f - n) / 2 * 1e3:.1f} us")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="blocks per way (medians)")
    parser.add_argument("--block", type=int, default=2000, help="steps per block")
    parser.add_argument("--sim-time", type=float, default=10.0, help="paper rover run, s (0: skip)")
    parser.add_argument("--rover-repeats", type=int, default=3)
    parser.add_argument("--tree", type=Path, help="time this checkout's code (default: this one)")
    args = parser.parse_args(argv)
    root = (args.tree or HERE).resolve()
    sys.path.insert(0, str(root))  # before any of its modules is imported
    from cosim_app.config import parse_scenario
    from cosim_app.fmu_build import build_all

    print(f"code: {root}")
    with tempfile.TemporaryDirectory() as tmp:
        fmus = {p.stem: p for p in build_all(Path(tmp) / "fmus")}
        for label, (example, fmu_name, native_type) in CASES.items():
            data = yaml.safe_load((root / "examples" / "fmu" / example).read_text().replace("2.0e5", "2.0e+5"))
            data["rover"]["wheel_defaults"]["contact"]["path"] = str(fmus[fmu_name])
            config = parse_scenario(copy.deepcopy(data), root / "examples" / "fmu").wheels[0].contact.params
            report(label, step_costs(config, args.repeats, args.block))
            if args.sim_time > 0:
                rover_cpu_per_sim(data, native_type, args.rover_repeats, args.sim_time, Path(tmp), root)
    return 0


if __name__ == "__main__":
    sys.exit(main())
