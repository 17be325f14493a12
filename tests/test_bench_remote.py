"""benchmarks/bench_remote.py's parts on tiny sizes: the terrain it lengthens, the figures it derives, the served
wheel it times (bit for bit the in-process one, the datagrams of the session protocol) and one whole run.
No timing is asserted."""
from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_remote.py"
_spec = importlib.util.spec_from_file_location("bench_remote", BENCH_PATH)
bench = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = bench  # its dataclass looks its module up
_spec.loader.exec_module(bench)


def test_terrain_reaches_past_the_front_rim_at_no_slip_speed():
    data = bench.rover_data(60.0)
    # paper rover: chassis at 0.5 m, front mount +0.25 m, radius 0.125 m, 1 rad/s * 0.125 m for 60 s, 0.5 m margin
    assert data["terrain"]["x_range_m"] == [0.0, math.ceil(0.5 + 0.25 + 0.125 + 0.125 * 60.0 + 0.5)]
    assert data["simulation"]["end_time_s"] == 60.0
    short = bench.rover_data(2.0)
    assert short["terrain"]["x_range_m"] == [0.0, 4.0]  # the example's own terrain is long enough
    assert bench.parsed(data).simulation.n_steps == 60000  # the overrides pass the scenario's checks


def test_srt_contact_and_realtime_overrides():
    data = bench.realtime(bench.remote_front(bench.rover_data(1.0), Path("/x/served.xml"), "SRT"), "abort")
    assert data["rover"]["wheels"][0]["contact"] == {"type": "dcp", "description": "/x/served.xml", "op_mode": "SRT"}
    assert "contact" not in data["rover"]["wheels"][1]
    assert data["simulation"]["realtime"] == {"enabled": True, "deadline_policy": "abort"}


def test_lateness_profile_per_tenth():
    lateness_s = np.concatenate((np.arange(100) * 1e-6 - 50e-6, np.full(5, np.nan)))  # -50..49 us, 5 not done
    profile = bench.lateness_profile(lateness_s)
    assert [p["from_step"] for p in profile] == list(range(0, 100, 10))
    assert profile[0] == {"from_step": 0, "p50_us": pytest.approx(-45.5), "max_us": pytest.approx(-41.0), "misses": 0}
    assert profile[-1] == {"from_step": 90, "p50_us": pytest.approx(44.5), "max_us": pytest.approx(49.0), "misses": 10}
    assert sum(p["misses"] for p in profile) == 49  # 1..49 us late; 0 is in time


def test_stopwatch_spans_step_zero_to_the_last():
    watch = bench._Stopwatch(5)
    assert watch.every_n_steps == 4
    watch.marks = {0: (10.0, 1.0), 4: (10.008, 1.002)}
    assert watch.per_sim(1e-3) == pytest.approx((2.0, 0.5))  # 8 ms wall and 2 ms CPU over 4 steps of 1 ms


def test_cpu_of_a_process_from_proc():
    if not Path("/proc/self/stat").exists():
        pytest.skip("no /proc")
    user_s, system_s = bench.process_user_system_s(os.getpid())
    times = os.times()
    assert 0.0 <= user_s <= times.user + 0.02 and 0.0 <= system_s <= times.system + 0.02
    assert bench.process_cpu_s(os.getpid()) == pytest.approx(user_s + system_s)
    assert bench.process_user_system_s(2 ** 22 + 1) is None  # above the kernel's pid limit: no such process


def test_median_of_passes_keeps_missing_figures_missing():
    passes = [{"median_us": 3.0, "server_user_us": None}, {"median_us": 1.0, "server_user_us": None},
              {"median_us": 2.0, "server_user_us": None}]
    assert bench.median_of_passes(passes) == {"median_us": 2.0, "server_user_us": None}


def test_thread_served_wheel_is_the_in_process_wheel_with_the_protocols_datagrams(tmp_path):
    data = bench.rover_data(0.03)
    steps = bench.recorded_steps(data, 30, tmp_path / "recorded")
    assert len(steps) == 30 and [s.t_s for s in steps[:2]] == [0.0, pytest.approx(1e-3)]
    with contextlib.ExitStack() as stack:
        served = stack.enter_context(bench.served_thread("NRT", tmp_path))
        remote = bench.started_slave(bench.remote_front(data, served.description))
        stack.callback(remote.end)
        local = bench.started_slave(data)
        assert np.array_equal(bench.step_results(remote, steps[:20]), bench.step_results(local, steps[:20]))
        # NRT step: Data(inputs), STC_do_step, STC_send_outputs out; their RSP_acks, NTF COMPUTING, COMPUTED,
        # SENDING_D and RUNNING (every state the slave enters, as DCPLib's slaves announce them) and Data(outputs) in
        assert bench.counted_datagrams(remote, steps[20:]) == (3.0, 7.0)
        # (data_out is counted after the send: the thread may not have got there yet)
        assert served.counters["data_in"] == 30 and served.counters["lost"] == served.counters["missing_inputs"] == 0
        figures = bench.timed_pass(remote.do_step, steps, None)
    assert figures["server_user_us"] is None and figures["median_us"] <= figures["p99_us"] <= figures["max_us"]


@pytest.mark.slow
def test_whole_run_on_tiny_sizes(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--steps", "30", "--repeats", "1", "--end-time", "0.05", "--srt-time", "0.3", "--json",
                       str(out)]) == 0
    result = json.loads(out.read_text())
    round_trip = result["round_trip"]
    peer = round_trip["dcplib_peer"]
    expected_cases = set(bench.ROUND_TRIP_CASES) | (set() if peer["missing"] else set(bench.DCPLIB_CASES))
    assert set(round_trip["cases"]) == expected_cases and round_trip["steps"] == 30
    assert peer["missing"] or peer["wrench_deviation_from_in_process"] < 1e-9  # the same law, in C
    assert round_trip["bit_identical_to_in_process"] == {bench.ROUND_TRIP_CASES[0]: True,
                                                        bench.ROUND_TRIP_CASES[1]: True}
    assert round_trip["datagrams_per_step"] == {"sent": 3.0, "received": 7.0}
    assert round_trip["goal"]["met"] == (round_trip["goal"]["measured_us"] <= bench.ROUND_TRIP_GOAL_US)
    assert set(result["rover"]["medians"]) == set(bench.ROVER_CASES)
    assert result["rover"]["ratios_to_in_process"]["in process"] == {"wall_per_sim": 1.0, "cpu_per_sim": 1.0}
    srt = result["srt"]
    assert srt["status"] == "ok" and srt["realtime"]["steps"] == 300
    assert srt["deadline_miss_share"] == srt["realtime"]["deadline_misses"] / 300
    assert srt["remote"]["op_mode"] == "SRT"
    printed = capsys.readouterr().out
    assert "goal: remote NRT (server process) median <= 100 us" in printed and "goal: deadline misses" in printed
