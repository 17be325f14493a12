"""cpu/sim of the paper rover per contact tier, from one run (issue: foundation benchmark).

Prints, for a 1 ms communication step on one core:
  * MBS floor: every contact returns a zero wrench and the chassis is held (what the orchestrator and
    Exudyn cost on their own),
  * penalty on both wheels, Bekker on both wheels (the default scenario's rover and terrain).
Each configuration is run ``--repeats`` times (default 5, interleaved) and the median is reported; numba kernels
are compiled in a warm-up run first. Usage: python benchmarks/bench_tiers.py [--sim-time 10]
"""
from __future__ import annotations

import argparse
import copy
import statistics
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim_app.config import parse_scenario  # noqa: E402
from cosim_app.scenario import run_scenario  # noqa: E402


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
    print(f"goal: bekker-bekker cpu/sim <= 0.05 (seed paper's Bekker model: 0.52); measured {results['bekker-bekker']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
