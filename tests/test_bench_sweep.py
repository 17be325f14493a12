"""benchmarks/bench_sweep.py on tiny sizes: the sweep it builds, the figures it derives from the timings, one
timed sweep on a 1-worker LocalCluster and (slow) one whole run. No timing is asserted."""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

BENCH_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_sweep.py"
_spec = importlib.util.spec_from_file_location("bench_sweep", BENCH_PATH)
bench = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = bench
_spec.loader.exec_module(bench)

TINY_END_TIME_S = 0.01  # ten 1 ms steps: the case's fixed costs (parsing, set-up, plots) dominate


def test_sweep_has_distinct_ramp_angles_over_the_whole_range_and_the_end_time():
    _, _, tasks = bench.load_benchmark_sweep(5, 0.5)
    angles = [t.data["terrain"]["ramp_angle_deg"] for t in tasks]
    assert angles == [0.0, 6.25, 12.5, 18.75, 25.0]
    assert all(t.data["simulation"]["end_time_s"] == 0.5 and t.kind == "scenario" for t in tasks)
    assert len({t.case_id for t in tasks}) == 5
    assert {Path(t.base_file) for t in tasks} == {bench.BASE_FILE.resolve()}


def test_overhead_is_the_workers_idle_share_per_case():
    # 2 workers, 10 cases of 1 s in 6 s of sweep: 12 worker-seconds, 10 of them running cases, 2 s over 10 cases
    assert bench.scheduling_overhead_s(2, 10, 6.0, 1.0) == pytest.approx(0.2)
    assert bench.scheduling_overhead_s(1, 4, 4.0, 1.0) == pytest.approx(0.0)  # back to back: none


def test_configurations_rotate_so_each_takes_every_place_once():
    orders = [bench.configurations((1, 2), r) for r in range(3)]
    assert orders[0] == ["bare", 1, 2]
    for place in range(3):
        assert sorted(map(str, (o[place] for o in orders))) == ["1", "2", "bare"]
    assert bench.configurations((1, 2), 3) == orders[0]


def test_sweep_figures_from_records():
    records = [{"wall_time_s": s, "cpu_time_s": s / 2, "worker": w}
               for s, w in ((1.0, "a"), (3.0, "b"), (2.0, "a"), (2.0, "a"))]
    warm_ups = [{"in_worker_s": 5.0, "round_trip_s": 6.0}, {"in_worker_s": 7.0, "round_trip_s": 8.0}]
    f = bench.sweep_figures(2, 4, records, 5.0, 0.2, 3.0, 1.0, warm_ups)
    assert f["cases_per_minute"] == pytest.approx(48.0)  # 4 cases in 5 s
    assert f["in_worker_median_s"] == 2.0 and f["cases_per_worker"] == [1, 3]
    assert f["overhead_per_case_s"] == pytest.approx(2 * 5.0 / 4 - 2.0)
    # 10 worker-seconds, 8 of them in cases: 0.5 s per case outside cases
    assert f["idle_per_case_s"] == pytest.approx(0.5) and f["in_worker_cpu_median_s"] == 1.0
    assert f["client_cpu_per_case_s"] == pytest.approx(0.05)
    assert (f["warm_up_in_worker_s"], f["warm_up_round_trip_s"]) == (6.0, 7.0)


def test_summary_ratios_to_the_bare_time():
    args = bench.argparse.Namespace(cases=4, end_time=0.5, repeats=2, workers=(1, 2))
    runs = {w: [dict.fromkeys(bench.MEDIAN_KEYS, 1.0) | {"cases_per_minute": cpm, "overhead_per_case_s": 0.25}
                for cpm in (10.0 * w, 30.0 * w)] for w in (1, 2)}
    bare = [([2.0, 2.0, 1.0, 9.0], [1.0] * 4), ([2.0, 4.0, 4.0, 4.0], [0.5] * 4)]
    result = bench.summarize(args, 9.0, bare, runs)
    assert result["bare"]["median_case_s"] == 3.0  # medians 2 and 4 per pass
    assert result["bare"]["median_case_cpu_s"] == 0.75
    assert result["bare"]["cases_per_minute"] == pytest.approx(20.0)
    one = result["dask"]["workers_1"]["medians"]
    assert one["cases_per_minute"] == 20.0 and one["overhead_over_bare"] == pytest.approx(0.25 / 3.0)
    assert one["in_worker_cpu_over_bare"] == pytest.approx(1.0 / 0.75)
    assert result["speed_up_2_vs_1_worker"] == pytest.approx(2.0)


@pytest.mark.filterwarnings("ignore:Port 8787 is already in use")  # another cluster on this machine has it
def test_one_timed_sweep_on_one_worker(tmp_path):
    spec, base_data, tasks = bench.load_benchmark_sweep(2, TINY_END_TIME_S)
    out = tmp_path / "sweep"
    f = bench.dask_pass(spec, base_data, tasks, 1, out)
    assert f["cases_per_worker"] == [2] and len(f["warm_ups"]) == 1
    assert f["cases_per_minute"] == pytest.approx(120.0 / f["sweep_wall_s"])
    assert f["overhead_per_case_s"] == pytest.approx(f["sweep_wall_s"] / 2 - f["in_worker_median_s"])
    assert f["idle_per_case_s"] >= 0.0
    assert f["warm_ups"][0]["round_trip_s"] >= f["warm_ups"][0]["in_worker_s"] > 0
    assert f["cluster_start_up_s"] > 0 and f["client_cpu_per_case_s"] > 0
    records = [json.loads((out / "cases" / t.case_id / "case.json").read_text()) for t in tasks]
    assert [r["status"] for r in records] == ["ok", "ok"]
    # one worker runs the cases one after the other: the sweep's wall time holds both, the median lies between
    assert f["sweep_wall_s"] >= sum(r["wall_time_s"] for r in records)
    assert f["in_worker_median_s"] == pytest.approx(sum(r["wall_time_s"] for r in records) / 2)
    assert all(r["figures"][0]["simulated_time_s"] == pytest.approx(TINY_END_TIME_S) for r in records)


@pytest.mark.slow
def test_whole_run_on_tiny_sizes(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--cases", "2", "--end-time", str(TINY_END_TIME_S), "--repeats", "1", "--workers", "1",
                       "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["machine"]["cores"] >= 1 and "cores" in result["note"]
    assert result["settings"] == {"cases": 2, "end_time_s": TINY_END_TIME_S, "repeats": 1, "workers": [1],
                                  "base": "examples/paper_rover.yaml"}
    assert len(result["bare"]["passes_s"]) == 1 and len(result["bare"]["passes_s"][0]) == 2
    assert len(result["bare"]["passes_cpu_s"][0]) == 2
    medians = result["dask"]["workers_1"]["medians"]
    assert set(bench.MEDIAN_KEYS) <= set(medians)
    assert medians["overhead_over_bare"] == pytest.approx(medians["overhead_per_case_s"]
                                                          / result["bare"]["median_case_s"])
    assert result["speed_up_2_vs_1_worker"] is None  # one cluster size only
    printed = capsys.readouterr().out
    assert "cases/min" in printed and "overhead per case" in printed
