"""cpu/sim of the paper rover per contact tier, from one run (issue: foundation benchmark).

Prints, for a 1 ms communication step on one core:
  * MBS floor: every contact returns a zero wrench and the chassis is held (what the orchestrator and
    Exudyn cost on their own),
  * penalty on both wheels, Bekker on both wheels (the default scenario's rover and terrain);
  * per wheel: one slave-proxy step of a penalty and of a Bekker wheel rolling on flat soil (the proxy
    cutting out the contact plane, the slave's kernel, the proxy's checks).
Each configuration is run ``--repeats`` times (default 5, interleaved) and the median is reported; numba kernels
are compiled in a warm-up run first. Usage: python benchmarks/bench_tiers.py [--sim-time 10]
"""
from __future__ import annotations

import argparse
import copy
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contact_slaves.bekker import BekkerSlave  # noqa: E402
from contact_slaves.penalty import PenaltySlave  # noqa: E402
from cosim.contract import WheelSpec, WheelState  # noqa: E402
from cosim.slave import SlaveProxy  # noqa: E402
from cosim.terrain import flat_terrain  # noqa: E402
from cosim_app.config import parse_scenario  # noqa: E402
from cosim_app.scenario import run_scenario  # noqa: E402

PER_WHEEL_STEPS = 20000


def configured(base: dict, contact: dict, sim_time_s: float, held: bool = False) -> dict:
    data = copy.deepcopy(base)
    data["simulation"]["end_time_s"] = sim_time_s
    data["rover"]["wheel_defaults"]["contact"] = contact
    if held:
        data["rover"]["fixed_chassis"] = True
    return data


def cpu_per_sim(data: dict, out: Path) -> float:
    scenario = parse_scenario(data, ROOT / "examples")
    return run_scenario(scenario, out, progress=False)["cpu_per_sim"]  # first step (set-up) excluded


def proxy_step_us(slave, steps: int = PER_WHEEL_STEPS) -> float:
    """CPU time of one proxy step of ``slave`` for a wheel rolling 1 cm deep on flat paper soil (us)."""
    proxy = SlaveProxy("w", slave)
    proxy.setup(WheelSpec("w", 0.125, 0.125, 2.0, 12, 0.01, 25.0, 1.62), flat_terrain((0.0, 4.0), (-0.2, 0.2), 0.01))
    proxy.start(0.0)
    state = WheelState("w", 0.0, np.array([1.0, 0.0, 0.115]), np.eye(3), np.array([0.1, 0.0, 0.0]),
                       np.array([0.0, 0.9, 0.0]))
    for n in range(200):  # compilation or cache load, first contact
        proxy.do_step(n * 1e-3, 1e-3, state)
    t0 = time.process_time()
    for n in range(steps):
        state.position_m[0] = 1.0 + 1e-5 * n
        proxy.do_step(n * 1e-3, 1e-3, state)
    return (time.process_time() - t0) / steps * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    base = yaml.safe_load((ROOT / "examples" / "paper_rover.yaml").read_text())
    cases = {
        "MBS floor (zero wrench, held rover)": configured(base, {"type": "none"}, args.sim_time, held=True),
        "penalty-penalty": configured(base, {"type": "penalty"}, args.sim_time),
        "bekker-bekker": configured(base, {"type": "bekker"}, args.sim_time),
    }
    with tempfile.TemporaryDirectory() as tmp:
        for data in cases.values():  # warm-up: numba compilation / cache load
            cpu_per_sim(configured(data, data["rover"]["wheel_defaults"]["contact"], 0.01,
                                   data["rover"].get("fixed_chassis", False)), Path(tmp) / "warm")
        runs = {name: [] for name in cases}
        for i in range(args.repeats):  # interleaved, so that machine noise hits every case alike
            for name, data in cases.items():
                runs[name].append(cpu_per_sim(data, Path(tmp) / f"run{i}"))
        results = {}
        for name, ratios in runs.items():
            results[name] = statistics.median(ratios)
            print(f"{name:<38} cpu/sim {results[name]:.4f}   (runs: {', '.join(f'{r:.4f}' for r in ratios)})")
    step_us = {k: v * 1e3 for k, v in results.items()}  # cpu seconds per simulated second at h = 1 ms -> us/step
    print(f"communication step 1 ms, simulated {args.sim_time:g} s per run, median of {args.repeats}")
    print("cpu per communication step: " + ", ".join(f"{k.split(' (')[0]} {v:.1f} us" for k, v in step_us.items()))
    wheels = {"penalty": PenaltySlave, "bekker": BekkerSlave}
    per_wheel = {name: [] for name in wheels}
    for _ in range(args.repeats):  # interleaved as above
        for name, cls in wheels.items():
            per_wheel[name].append(proxy_step_us(cls()))
    print("cpu per wheel and step (slave proxy: contact plane, kernel, checks): " + ", ".join(
        f"{name} {statistics.median(times):.1f} us" for name, times in per_wheel.items()))
    print(f"goal: bekker-bekker cpu/sim <= 0.05 (seed paper's Bekker model: 0.52); measured {results['bekker-bekker']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
