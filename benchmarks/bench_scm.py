"""SCM cost, from one run of each configuration (issue: SCM benchmark).

Prints:
  * one SCM wheel at a 10 mm grid: CPU per communication step (the slave's step + staging + commit),
    rolling at 0.1 m/s with 15 mm sinkage on fresh soil, on a 4 m and on a 40 m terrain (cost must not
    grow with the terrain), and the terrain's memory;
  * cpu/sim of the paper rover (flat then 20 deg, 10 s simulated, 1 ms step) for SCM-SCM, SCM-Bekker and
    Bekker-Bekker, the ratio SCM-Bekker / SCM-SCM (seed paper: 0.80), and the same ratio for the contact
    models alone (MBS floor subtracted).
Medians of ``--repeats`` interleaved runs (default 5). Usage: python benchmarks/bench_scm.py [--sim-time 10]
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

from contact_slaves import SLAVE_TYPES  # noqa: E402
from contact_slaves.scm import ScmSlave  # noqa: E402
from cosim.config import parse_scenario  # noqa: E402
from cosim.contract import WheelSpec, WheelState  # noqa: E402
from cosim.scenario import run_scenario  # noqa: E402
from cosim.terrain import flat_terrain  # noqa: E402


def scm_wheel_step_us(length_m: float, steps: int = 4000) -> tuple[float, int]:
    terrain = flat_terrain((0.0, length_m), (-0.2, 0.2), 0.01)
    slave = ScmSlave()
    slave.setup(WheelSpec("w", 0.125, 0.125, 2.0, 12, 0.01, 25.0, 1.62), terrain)
    slave.start(0.0)
    speed, spin = 0.1, 0.9
    x0 = 0.5

    def state(n):
        angle = spin * n * 1e-3
        c, s = np.cos(angle), np.sin(angle)
        rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        return WheelState("w", n * 1e-3, np.array([x0 + speed * n * 1e-3, 0.0, 0.125 - 0.015]), rot,
                          np.array([speed, 0.0, 0.0]), np.array([0.0, spin, 0.0]))

    for n in range(200):  # warm-up (compilation, first contact)
        slave.do_step(n * 1e-3, 1e-3, state(n))
        terrain.commit()
    t0 = time.process_time()
    for n in range(200, 200 + steps):
        slave.do_step(n * 1e-3, 1e-3, state(n))
        terrain.commit()
    return (time.process_time() - t0) / steps * 1e6, terrain.memory_bytes


def rover_cpu_per_sim(base, front, rear, sim_time_s, out, held=False):
    data = copy.deepcopy(base)
    data["simulation"]["end_time_s"] = sim_time_s
    data["rover"]["wheels"][0]["contact"] = front
    data["rover"]["wheels"][1]["contact"] = rear
    if held:
        data["rover"]["fixed_chassis"] = True
    scenario = parse_scenario(data, SLAVE_TYPES, ROOT / "examples")
    return run_scenario(scenario, out, progress=False)["cpu_per_sim"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    median = statistics.median

    scm_wheel_step_us(4.0, 10)  # compile
    small, large = [], []
    for _ in range(args.repeats):  # interleaved against machine noise
        small.append(scm_wheel_step_us(4.0))
        large.append(scm_wheel_step_us(40.0))
    print(f"one SCM wheel, 10 mm grid: {median(s[0] for s in small):.1f} us per step on a 4 m x 0.4 m terrain, "
          f"{median(s[0] for s in large):.1f} us on 40 m x 0.4 m (ratio {median(s[0] for s in large) / median(s[0] for s in small):.2f}; goal <= 0.3 ms, cost independent of the terrain)")
    nodes_small, nodes_large = 401 * 41, 4001 * 41
    print(f"terrain memory with SCM layers: {small[0][1] / 1e6:.2f} MB for {nodes_small} nodes, "
          f"{large[0][1] / 1e6:.2f} MB for {nodes_large} nodes ({large[0][1] / nodes_large:.0f} bytes per node)")

    base = yaml.safe_load((ROOT / "examples" / "paper_rover.yaml").read_text())
    scm, bekker, none = {"type": "scm"}, {"type": "bekker"}, {"type": "none"}
    cases = {"SCM-SCM": (scm, scm, False), "SCM-Bekker": (scm, bekker, False), "Bekker-Bekker": (bekker, bekker, False),
             "MBS floor": (none, none, True)}
    with tempfile.TemporaryDirectory() as tmp:
        for front, rear, held in cases.values():  # warm-up: numba compilation / cache load
            rover_cpu_per_sim(base, front, rear, 0.01, Path(tmp) / "warm", held)
        runs = {name: [] for name in cases}
        for i in range(args.repeats):  # interleaved against machine noise
            for name, (front, rear, held) in cases.items():
                runs[name].append(rover_cpu_per_sim(base, front, rear, args.sim_time, Path(tmp) / f"{name}{i}", held))
        results = {name: median(ratios) for name, ratios in runs.items()}
        for name, ratios in runs.items():
            print(f"{name:<14} cpu/sim {results[name]:.4f}   (runs: {', '.join(f'{r:.4f}' for r in ratios)})")
    ratio = results["SCM-Bekker"] / results["SCM-SCM"]
    floor = results["MBS floor"]
    contact_ratio = (results["SCM-Bekker"] - floor) / (results["SCM-SCM"] - floor)
    print(f"SCM-Bekker / SCM-SCM = {ratio:.3f} (seed paper 0.80, goal <= 0.55); contact models alone "
          f"(MBS floor {floor:.4f} subtracted): {contact_ratio:.3f}")
    print(f"goal SCM-SCM cpu/sim <= 0.5 (seed paper 6.44): measured {results['SCM-SCM']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
