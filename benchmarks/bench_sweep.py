"""Sweep throughput on Dask with 1 and 2 workers against the bare run time of the same cases.

The sweep: the paper rover (examples/paper_rover.yaml) over ``--end-time`` simulated seconds, ``--cases`` cases
of a grid over terrain.ramp_angle_deg (0..25 deg; the rover does not reach the ramp in a short run, so the cases
cost about the same: distinct data, distinct case ids, equal work). Per repeat (``--repeats``, the order of the
configurations rotated from one repeat to the next) it measures:

* bare: ``cosim_app.sweep_run.run_case(task)`` called in this process for every case, after one warm-up case
  for the whole benchmark (imports, numba's cache); per case the record's ``wall_time_s`` (what a worker
  measures around the same call);
* Dask, for each ``--workers`` count: a fresh LocalCluster (``dask_client``: loopback, single-threaded worker
  processes) with its start-up timed; one warm-up case per fresh worker (pinned to it), timed inside the worker
  (the record's wall_time_s) and from the client (submit to result: unpickling, the module imports, the result's
  way back included); then ``run_sweep`` of all cases into a fresh ``--out`` folder, timed around the call: cases
  per minute, the in-worker wall time per case, and the scheduling overhead per case
  = workers x sweep wall / cases - median in-worker case time (what a case costs the sweep beyond its own run:
  submitting, scheduling, sending the result files back, writing them, idle workers), and the same with the mean
  in-worker time ("idle": the workers' time outside cases per case, never negative); the case's CPU time in the
  worker against the bare one (the wall ratio rises when the cores are shared, the CPU ratio much less); the CPU
  this process (the client and, for a LocalCluster, the scheduler) spent per case.
Medians over the repeats; ratios to the bare case time and of 2 to 1 worker. Start-up and warm-up are not part
of the per-case overhead. The figures are this machine's: with 2 cores, 2 workers compete with the client and
the scheduler (and each other's plots and file writes) for the cores.
Usage: python benchmarks/bench_sweep.py [--cases N] [--end-time S] [--repeats R] [--workers 1 2] [--json FILE]
"""
from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_revisions import load_average, machine  # noqa: E402
from cosim_app.config import load_yaml  # noqa: E402
from cosim_app.sweep import parse_sweep  # noqa: E402
from cosim_app.sweep_run import dask_client, plan_cases, quiet_dask_logs, run_case, run_sweep  # noqa: E402

EXAMPLES = ROOT / "examples"
BASE_FILE = EXAMPLES / "paper_rover.yaml"
MAX_RAMP_DEG = 25.0
CORES_NOTE = ("{cores} cores: with 2 workers, the workers, the client and the scheduler (one process: this one) "
              "compete for them; the 2-worker figures are this machine's, not a cluster's")


# -- the sweep ------------------------------------------------------------------------------------------------
def sweep_data(cases: int, end_time_s: float) -> dict:
    """A sweep file's data: ``cases`` ramp angles from 0 to 25 deg, each run for ``end_time_s``."""
    angles = [round(float(a), 6) for a in np.linspace(0.0, MAX_RAMP_DEG, cases)]
    return {"base": BASE_FILE.name, "grid": {"terrain.ramp_angle_deg": angles, "simulation.end_time_s": [end_time_s]}}


def load_benchmark_sweep(cases: int, end_time_s: float):
    """(spec, base data, tasks in the sweep's order)."""
    spec = parse_sweep(sweep_data(cases, end_time_s), EXAMPLES)
    base_data = load_yaml(spec.base)
    _, _, tasks = plan_cases(spec, base_data)
    if len(tasks) != cases:
        raise RuntimeError(f"{cases} cases planned, {len(tasks)} distinct: the angles must differ")
    return spec, base_data, list(tasks.values())


def checked(record: dict) -> dict:
    if record["status"] != "ok":
        raise RuntimeError(f"case {record['case_id']}: {record['status']}: {record['error']}")
    return record


# -- bare -----------------------------------------------------------------------------------------------------
def bare_warm_up(task) -> float:
    """The first case in this process (imports, numba's cache): its in-record wall time."""
    return checked(run_case(task)["record"])["wall_time_s"]


def bare_pass(tasks) -> tuple[list[float], list[float]]:
    """Every case run in this process: each record's wall_time_s and cpu_time_s."""
    records = [checked(run_case(task)["record"]) for task in tasks]
    return [r["wall_time_s"] for r in records], [r["cpu_time_s"] for r in records]


# -- on Dask --------------------------------------------------------------------------------------------------
def warm_up_workers(client, task) -> list[dict]:
    """One case on every (fresh) worker, pinned to it: in-worker wall time and the client's submit-to-result."""
    from distributed import as_completed

    addresses = sorted(client.scheduler_info()["workers"])
    t0 = time.perf_counter()
    futures = {client.submit(run_case, task, key=f"bench-warm-up-{k}", pure=False, workers=[address],
                             allow_other_workers=False): address for k, address in enumerate(addresses)}
    warm_ups = []
    for future in as_completed(futures):
        round_trip_s = time.perf_counter() - t0
        record = checked(future.result()["record"])
        warm_ups.append({"worker": futures[future], "in_worker_s": record["wall_time_s"],
                         "round_trip_s": round_trip_s})
        future.release()
    return warm_ups


def dask_pass(spec, base_data, tasks, workers: int, out: Path) -> dict:
    """A fresh cluster of ``workers``: its start-up, the warm-up per worker, then the timed sweep into ``out``."""
    arrivals = []
    with contextlib.ExitStack() as stack:
        t0 = time.perf_counter()
        client = stack.enter_context(dask_client(None, workers))
        client.wait_for_workers(workers)
        start_up_s = time.perf_counter() - t0
        warm_ups = warm_up_workers(client, tasks[0])
        wall0, cpu0 = time.perf_counter(), time.process_time()
        run = run_sweep(spec, base_data, out, client, progress=False, on_record=arrivals.append)
        sweep_wall_s, client_cpu_s = time.perf_counter() - wall0, time.process_time() - cpu0
        t1 = time.perf_counter()
    shut_down_s = time.perf_counter() - t1
    if run.ran != len(tasks) or run.skipped:
        raise RuntimeError(f"{workers} workers: ran {run.ran} of {len(tasks)} cases, skipped {run.skipped}: "
                           f"{out} was not fresh")
    return sweep_figures(workers, len(tasks), [checked(r) for r in arrivals], sweep_wall_s, client_cpu_s,
                         start_up_s, shut_down_s, warm_ups)


def sweep_figures(workers: int, cases: int, records, sweep_wall_s: float, client_cpu_s: float, start_up_s: float,
                  shut_down_s: float, warm_ups) -> dict:
    in_worker = [r["wall_time_s"] for r in records]
    median_in_worker_s = statistics.median(in_worker)
    # with the mean, the overhead is the workers' time outside cases per case: never negative (a worker runs its
    # cases one after the other inside the sweep's wall time); the median's version can dip below 0 when the
    # case times spread
    idle_per_case_s = scheduling_overhead_s(workers, cases, sweep_wall_s, statistics.fmean(in_worker))
    per_worker = {}
    for r in records:
        per_worker[r["worker"]] = per_worker.get(r["worker"], 0) + 1
    return {"workers": workers, "cases": cases, "sweep_wall_s": sweep_wall_s,
            "cases_per_minute": 60.0 * cases / sweep_wall_s, "in_worker_median_s": median_in_worker_s,
            "overhead_per_case_s": scheduling_overhead_s(workers, cases, sweep_wall_s, median_in_worker_s),
            "idle_per_case_s": idle_per_case_s,
            "in_worker_cpu_median_s": statistics.median(r["cpu_time_s"] for r in records),
            "client_cpu_per_case_s": client_cpu_s / cases, "cases_per_worker": sorted(per_worker.values()),
            "cluster_start_up_s": start_up_s, "cluster_shut_down_s": shut_down_s,
            "warm_up_in_worker_s": statistics.median(w["in_worker_s"] for w in warm_ups),
            "warm_up_round_trip_s": statistics.median(w["round_trip_s"] for w in warm_ups), "warm_ups": warm_ups}


def scheduling_overhead_s(workers: int, cases: int, sweep_wall_s: float, case_s: float) -> float:
    """What a case costs the sweep beyond its own run: the workers' time per case less the case's run time."""
    return workers * sweep_wall_s / cases - case_s


# -- the run --------------------------------------------------------------------------------------------------
def configurations(worker_counts, repeat: int) -> list:
    """"bare" and the worker counts, rotated by one place per repeat (drifts in the machine's load spread out)."""
    order = ["bare", *worker_counts]
    shift = repeat % len(order)
    return order[shift:] + order[:shift]


def measure(args, tmp: Path) -> dict:
    import distributed  # noqa: F401 - its import sets the "distributed" log level: quiet it afterwards

    quiet_dask_logs()  # the nanny's "still alive after 4 s, killing" on a slow shut-down: not part of the table
    spec, base_data, tasks = load_benchmark_sweep(args.cases, args.end_time)
    bare_warm_up_s = bare_warm_up(tasks[0])
    bare, dask_runs = [], {w: [] for w in args.workers}
    with warnings.catch_warnings():
        # the scheduler's HTTP endpoint moves to a free loopback port when another cluster here has 8787
        warnings.filterwarnings("ignore", message="Port 8787 is already in use", category=UserWarning)
        for repeat in range(args.repeats):
            for configuration in configurations(args.workers, repeat):
                if configuration == "bare":
                    bare.append(bare_pass(tasks))
                else:
                    out = tmp / f"repeat{repeat}_workers{configuration}"
                    dask_runs[configuration].append(dask_pass(spec, base_data, tasks, configuration, out))
    return summarize(args, bare_warm_up_s, bare, dask_runs)


def median_of(runs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in runs)


MEDIAN_KEYS = ("sweep_wall_s", "cases_per_minute", "in_worker_median_s", "overhead_per_case_s", "idle_per_case_s",
               "in_worker_cpu_median_s",
               "client_cpu_per_case_s", "cluster_start_up_s", "cluster_shut_down_s", "warm_up_in_worker_s",
               "warm_up_round_trip_s")


def summarize(args, bare_warm_up_s: float, bare: list[tuple[list[float], list[float]]], dask_runs: dict) -> dict:
    """Medians over the repeats (per bare pass: the median case), ratios to the bare case time."""
    bare_case_s = statistics.median(statistics.median(wall) for wall, _ in bare)
    bare_cpu_s = statistics.median(statistics.median(cpu) for _, cpu in bare)
    dask = {}
    for workers, runs in dask_runs.items():
        m = {key: median_of(runs, key) for key in MEDIAN_KEYS}
        m.update(overhead_over_bare=m["overhead_per_case_s"] / bare_case_s,
                 idle_over_bare=m["idle_per_case_s"] / bare_case_s,
                 in_worker_over_bare=m["in_worker_median_s"] / bare_case_s,
                 in_worker_cpu_over_bare=m["in_worker_cpu_median_s"] / bare_cpu_s,
                 warm_up_over_bare=m["warm_up_in_worker_s"] / bare_case_s,
                 bare_cases_per_minute_per_worker=60.0 / bare_case_s)
        dask[f"workers_{workers}"] = {"medians": m, "repeats": runs}
    one, two = dask.get("workers_1"), dask.get("workers_2")
    speed_up = (two["medians"]["cases_per_minute"] / one["medians"]["cases_per_minute"]) if one and two else None
    return {"settings": {"cases": args.cases, "end_time_s": args.end_time, "repeats": args.repeats,
                         "workers": list(args.workers), "base": str(BASE_FILE.relative_to(ROOT))},
            "bare": {"warm_up_s": bare_warm_up_s, "median_case_s": bare_case_s, "median_case_cpu_s": bare_cpu_s,
                     "passes_s": [wall for wall, _ in bare], "passes_cpu_s": [cpu for _, cpu in bare],
                     "cases_per_minute": 60.0 / bare_case_s},
            "dask": dask, "speed_up_2_vs_1_worker": speed_up}


# -- the table ------------------------------------------------------------------------------------------------
def print_result(result: dict) -> None:
    m, load, s = result["machine"], result["load_average_1_5_15_min"], result["settings"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, {m['platform']}, Python {m['python']}"
          + (f"; load average (1 min) {load['start'][0]:.1f} at the start, {load['end'][0]:.1f} at the end"
             if load["start"] and load["end"] else ""))
    print(f"note: {result['note']}")
    bare = result["bare"]
    print(f"sweep: {s['cases']} cases of {s['base']} (ramp angle 0..{MAX_RAMP_DEG:g} deg), {s['end_time_s']:g} s "
          f"simulated each; medians of {s['repeats']} repeats")
    print(f"bare run_case in this process: {bare['median_case_s']:.3f} s per case (median; cpu "
          f"{bare['median_case_cpu_s']:.3f} s), {bare['cases_per_minute']:.1f} cases/min; first case in the process "
          f"(warm-up) {bare['warm_up_s']:.3f} s")
    print(f"  {'workers':<8}{'cases/min':>10}{'x bare':>8}{'in-worker s':>12}{'x bare':>8}{'cpu x bare':>11}"
          f"{'overhead ms':>12}{'x bare':>8}{'idle ms':>9}{'x bare':>8}{'client cpu ms':>14}{'start-up s':>11}"
          f"{'warm-up s':>10}{'x bare':>8}{'round trip s':>13}")
    for name, d in result["dask"].items():
        f = d["medians"]
        print(f"  {name.split('_')[1]:<8}{f['cases_per_minute']:10.1f}"
              f"{f['cases_per_minute'] / bare['cases_per_minute']:8.2f}{f['in_worker_median_s']:12.3f}"
              f"{f['in_worker_over_bare']:8.2f}{f['in_worker_cpu_over_bare']:11.2f}"
              f"{f['overhead_per_case_s'] * 1e3:12.1f}{f['overhead_over_bare']:8.3f}"
              f"{f['idle_per_case_s'] * 1e3:9.1f}{f['idle_over_bare']:8.3f}"
              f"{f['client_cpu_per_case_s'] * 1e3:14.1f}{f['cluster_start_up_s']:11.2f}"
              f"{f['warm_up_in_worker_s']:10.2f}{f['warm_up_over_bare']:8.2f}{f['warm_up_round_trip_s']:13.2f}")
    print("  overhead per case = workers x sweep wall / cases - median in-worker case time; idle: the same with the "
          "mean (the workers' time outside cases, per case); start-up and warm-up excluded from both; in-worker "
          "cpu: the case's process_time; client cpu: this process (client + scheduler) per case; warm-up: the "
          "first case on a fresh worker, in the worker and submit-to-result")
    if result["speed_up_2_vs_1_worker"] is not None:
        print(f"speed-up 2 vs 1 worker (cases/min): {result['speed_up_2_vs_1_worker']:.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=8, help="cases in the sweep (distinct ramp angles)")
    parser.add_argument("--end-time", type=float, default=1.0, help="simulated seconds per case")
    parser.add_argument("--repeats", type=int, default=3, help="passes of every configuration, interleaved")
    parser.add_argument("--workers", type=int, nargs="+", default=(1, 2), help="LocalCluster sizes to measure")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args(argv)
    if args.cases < 2 or args.repeats < 1 or min(args.workers) < 1:
        parser.error("--cases >= 2, --repeats >= 1 and --workers >= 1")
    result = {"machine": machine(), "load_average_1_5_15_min": {"start": load_average()}}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        result.update(measure(args, Path(tmp)))
    result["load_average_1_5_15_min"]["end"] = load_average()
    result["note"] = CORES_NOTE.format(cores=result["machine"]["cores"])
    print_result(result)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
