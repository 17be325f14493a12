"""cosim.interrupt.time_limit: a run stops at its first step after the wall-clock limit, with its results kept and
summary.json saying why; the limit is the thread's own (a Dask worker may run several cases at once)."""
from __future__ import annotations

import json
import threading
import time

import pytest

from conftest import flat_rover, run
from cosim.errors import Interrupted, TimeLimitExceeded
from cosim.interrupt import PENDING, time_limit


def long_flat_rover(end_time_s: float) -> dict:
    """Flat soil long enough for the rover never to reach its end (about 0.12 m/s for 120 s)."""
    data = flat_rover({"type": "bekker"}, end_time_s=end_time_s)
    data["terrain"].update(x_range_m=[0.0, 40.0], spacing_m=0.05)
    return data


def test_a_run_past_its_limit_stops_with_its_results_kept(tmp_path):
    out = tmp_path / "run"
    start = time.perf_counter()
    with pytest.raises(TimeLimitExceeded) as info, time_limit(5.0):  # past the set-up (a few s at most)
        run(long_flat_rover(end_time_s=120.0), out)
    elapsed = time.perf_counter() - start
    assert isinstance(info.value, Interrupted)  # the run treats it as a stop, not as a failure of the physics
    assert "time limit of 5 s" in str(info.value) and "at t=" in str(info.value)
    assert 5.0 <= elapsed < 60.0  # 120 s simulated would take far longer on any machine
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and "time limit of 5 s" in summary["error"]
    assert 0.0 < summary["simulated_time_s"] < 120.0
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) > 2  # the CSV up to the stop
    assert not PENDING.limits_reached  # the limit is gone with its block


def test_a_run_within_its_limit_is_not_touched(tmp_path):
    with time_limit(600.0):
        frame, summary = run(flat_rover({"type": "bekker"}, end_time_s=0.2), tmp_path / "run")
    assert summary["status"] == "ok" and summary["steps"] == 200


def test_another_threads_limit_does_not_stop_this_run(tmp_path):
    reached = threading.Event()

    def other_case():
        with time_limit(0.01):
            time.sleep(0.2)  # its limit is reached while this thread's run steps
            reached.set()
            time.sleep(1.0)

    other = threading.Thread(target=other_case)
    other.start()
    try:
        frame, summary = run(flat_rover({"type": "bekker"}, end_time_s=1.0), tmp_path / "run")
    finally:
        other.join()
    assert reached.is_set() and summary["status"] == "ok" and summary["steps"] == 1000
    assert not PENDING.limits_reached


def test_no_limit():
    with time_limit(None):
        assert not PENDING.limits_reached
