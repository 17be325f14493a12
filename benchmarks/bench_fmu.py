"""Overhead of the FMU slave adapter per wheel and step, beyond the FMU's own work (issue: FMU benchmark).

For the penalty contact FMU (FMI 2.0) and the Bekker contact FMU (FMI 3.0), both built from fmus/:
  * t_adapter: one slave-proxy step of the FmuSlave (the proxy cutting out the contact plane, state and
    plane -> FMU inputs, set, doStep, get, outputs -> world wrench, checks), in a loop on a rolling wheel state;
  * t_fmu: the FMU alone, fmpy's raw ctypes calls with fixed inputs (set + doStep + get) -- the FMU's own
    work plus the unavoidable C call cost;
  * overhead = t_adapter - t_fmu, per wheel per step (goal <= 20 us);
and, for the paper rover over 10 s, cpu/sim with the FMU slaves against the native slaves.
Medians of --repeats (default 5). Usage: python benchmarks/bench_fmu.py
"""
from __future__ import annotations

import argparse
import copy
import statistics
import sys
import tempfile
import time
from ctypes import byref, c_double, c_uint32
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim_app.config import parse_scenario  # noqa: E402
from cosim.contract import WheelSpec, WheelState  # noqa: E402
from cosim.fmu import FmuSlave  # noqa: E402
from cosim.slave import SlaveProxy  # noqa: E402
from cosim_app.fmu_build import build_all  # noqa: E402
from cosim_app.scenario import run_scenario  # noqa: E402
from cosim.terrain import flat_terrain  # noqa: E402


def adapter_and_fmu_us(config, steps=20000):
    terrain = flat_terrain((0.0, 4.0), (-0.2, 0.2), 0.01)
    proxy = SlaveProxy("w", FmuSlave(config))  # it serves the contact plane, as in a run
    proxy.setup(WheelSpec("w", 0.125, 0.125, 2.0, 12, 0.01, 25.0, 1.62), terrain)
    proxy.start(0.0)
    slave = proxy.slave
    state = WheelState("w", 0.0, np.array([1.0, 0.0, 0.11]), np.eye(3), np.array([0.1, 0.0, 0.0]),
                       np.array([0.0, 0.9, 0.0]))
    for n in range(200):
        proxy.do_step(n * 1e-3, 1e-3, state)
    t0 = time.process_time()
    for n in range(steps):
        state.position_m[0] = 1.0 + 1e-4 * n
        proxy.do_step(n * 1e-3, 1e-3, state)
    adapter = (time.process_time() - t0) / steps * 1e6
    # the FMU alone: fixed inputs, raw calls
    fmu, component = slave.fmu, slave.fmu.component
    n_in, n_out = len(slave._in_values), 6
    vr_in = (c_uint32 * n_in)(*range(n_in))
    values_in, values_out = (c_double * n_in)(*slave._in_values), (c_double * n_out)()
    vr_out = (c_uint32 * n_out)(*[0] * n_out)
    if slave.description.fmiVersion.startswith("2"):
        def raw(t):
            fmu.fmi2SetReal(component, vr_in, n_in, values_in)
            fmu.fmi2DoStep(component, t, 1e-3, 1)
            fmu.fmi2GetReal(component, vr_out, n_out, values_out)
    else:
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64
        flags, last = [fmi3Boolean() for _ in range(3)], fmi3Float64()

        def raw(t):
            fmu.fmi3SetFloat64(component, vr_in, n_in, values_in, n_in)
            fmu.fmi3DoStep(component, t, 1e-3, fmi3Boolean(True), byref(flags[0]), byref(flags[1]),
                           byref(flags[2]), byref(last))
            fmu.fmi3GetFloat64(component, vr_out, n_out, values_out, n_out)
    t0 = time.process_time()
    for n in range(steps):
        raw(n * 1e-3)
    alone = (time.process_time() - t0) / steps * 1e6
    proxy.end()
    return adapter, alone


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sim-time", type=float, default=10.0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmus = {p.stem: p for p in build_all(Path(tmp) / "fmus")}
        cases = {"penalty_contact (FMI 2.0)": ("penalty_fmu.yaml", "penalty_contact", "penalty"),
                 "bekker_contact (FMI 3.0)": ("bekker_fmu3.yaml", "bekker_contact", "bekker")}
        for label, (example, fmu_name, native_type) in cases.items():
            data = yaml.safe_load((ROOT / "examples" / "fmu" / example).read_text().replace("2.0e5", "2.0e+5"))
            data["rover"]["wheel_defaults"]["contact"]["path"] = str(fmus[fmu_name])
            scenario = parse_scenario(copy.deepcopy(data), ROOT / "examples" / "fmu")
            config = scenario.wheels[0].contact.params
            pairs = [adapter_and_fmu_us(config) for _ in range(args.repeats)]
            adapter = statistics.median(p[0] for p in pairs)
            alone = statistics.median(p[1] for p in pairs)
            print(f"{label}: adapter step {adapter:.1f} us, FMU alone {alone:.1f} us -> overhead "
                  f"{adapter - alone:.1f} us per wheel per step (goal <= 20 us)")
            data["simulation"]["end_time_s"] = args.sim_time
            native = copy.deepcopy(data)
            native["rover"]["wheel_defaults"]["contact"] = {"type": native_type}
            ratios = {"fmu": [], "native": []}
            for i in range(args.repeats):
                for kind, d in (("fmu", data), ("native", native)):
                    s = parse_scenario(copy.deepcopy(d), ROOT / "examples" / "fmu")
                    ratios[kind].append(run_scenario(s, Path(tmp) / f"{kind}{i}", progress=False)["cpu_per_sim"])
            f, n = statistics.median(ratios["fmu"]), statistics.median(ratios["native"])
            print(f"  paper rover, both wheels: cpu/sim FMU {f:.4f}, native {n:.4f}; "
                  f"difference per wheel and step {(f - n) / 2 * 1e3:.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
