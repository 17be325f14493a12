"""The ``cosim`` command line, run as a subprocess on short scenarios derived from the paper rover."""
from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

ROOT = Path(__file__).parents[1]
EXAMPLE = ROOT / "examples" / "paper_rover.yaml"
UNIT_SUFFIX = re.compile(r"(_m|_N|_Nm|_s|_m_per_s|_rad_per_s|_m2|_rad|\.slip)$")


@pytest.fixture(scope="module")
def example() -> dict:
    with open(EXAMPLE) as f:
        return yaml.safe_load(f)


def short_scenario(example, end_time_s=0.5, **simulation) -> dict:
    data = copy.deepcopy(example)
    data["simulation"].update(end_time_s=end_time_s, **simulation)
    return data


def write(directory: Path, name: str, data) -> Path:
    path = directory / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def cosim(cwd: Path, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim_app.cli", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def assert_one_line_error(proc, returncode, *fragments):
    assert proc.returncode == returncode, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error:"), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], f"{fragment!r} not in {lines[0]!r}"
    return lines[0]


# -- validate ------------------------------------------------------------------------------------------
def test_validate_good_file(tmp_path, example):
    write(tmp_path, "good.yaml", short_scenario(example))
    proc = cosim(tmp_path, "validate", "good.yaml")
    assert proc.returncode == 0, proc.stderr
    assert "ok" in proc.stdout and "2 wheels" in proc.stdout
    assert "front=bekker" in proc.stdout and "rear=bekker" in proc.stdout
    assert "500 steps" in proc.stdout
    assert proc.stderr == ""


def _contact_typo(d):
    d["rover"]["wheels"][1]["contact"] = {"type": "penalty", "stifness_N_per_m": 1.0e5}


def _negative_radius(d):
    d["rover"]["wheel_defaults"]["radius_m"] = -0.1


def _unknown_slave(d):
    d["rover"]["wheels"][0]["contact"] = {"type": "elastic"}


def _missing_terrain(d):
    del d["terrain"]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("mutate, path", [
    pytest.param(_contact_typo, "rover.wheels[1].contact.stifness_N_per_m", id="unknown-key"),
    pytest.param(_negative_radius, "rover.wheel_defaults.radius_m", id="negative"),
    pytest.param(_unknown_slave, "rover.wheels[0].contact.type", id="unknown-slave"),
    pytest.param(_missing_terrain, "terrain", id="missing"),
])
def test_bad_file_one_line_exit_2(tmp_path, example, command, mutate, path):
    data = short_scenario(example)
    mutate(data)
    write(tmp_path, "bad.yaml", data)
    extra = ("--out", "out", "--quiet") if command == "run" else ()
    assert_one_line_error(cosim(tmp_path, command, "bad.yaml", *extra), 2, "error: bad.yaml: ", f" {path}: ")
    assert not (tmp_path / "out").exists()  # rejected before anything is written


# -- run: a good short scenario ----------------------------------------------------------------------------
@pytest.fixture(scope="module", params=[0.5, 0.305], ids=["end-on-record", "end-between-records"])
def good_run(request, tmp_path_factory, example):
    directory = tmp_path_factory.mktemp("good_run")
    data = short_scenario(example, end_time_s=request.param)
    write(directory, "good.yaml", data)
    proc = cosim(directory, "run", "good.yaml", "--out", "results")
    return {"proc": proc, "data": data, "out": directory / "results"}


def test_run_good_scenario(good_run):
    proc = good_run["proc"]
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "wheel front" in proc.stdout and "wheel rear" in proc.stdout
    assert (good_run["out"] / "timeseries.csv").is_file()
    assert (good_run["out"] / "summary.json").is_file()


def test_timeseries_columns(good_run):
    df = pd.read_csv(good_run["out"] / "timeseries.csv")
    for column in ("time_s", "front.force_z_N", "rear.sinkage_m", "front.slip", "front.wheel_load_N", "chassis.x_m"):
        assert column in df.columns
    assert df.columns[0] == "time_s"
    no_unit = [c for c in df.columns if not UNIT_SUFFIX.search(c)]
    assert not no_unit, f"columns without a unit suffix: {no_unit}"
    for wheel in ("front", "rear"):
        for quantity in ("force_z_N", "wheel_load_N", "sinkage_m", "slip"):
            assert np.all(np.isfinite(df[f"{wheel}.{quantity}"])), f"{wheel}.{quantity}"


def test_timeseries_time_grid(good_run):
    sim = good_run["data"]["simulation"]
    h, every, end = sim["communication_step_s"], sim["record_every_steps"], sim["end_time_s"]
    t0 = sim.get("t0_s", 0.0)
    n_steps = round((end - t0) / h)
    expected = [t0 + k * every * h for k in range(n_steps // every + 1)]
    if n_steps % every:
        expected.append(t0 + n_steps * h)
    t = pd.read_csv(good_run["out"] / "timeseries.csv")["time_s"].to_numpy()
    assert len(t) == len(expected)
    np.testing.assert_allclose(t, expected, rtol=0, atol=1e-12)
    assert abs(t[-1] - end) <= 1e-12
    assert np.all(np.diff(t) > 0)


def test_summary(good_run):
    summary = json.loads((good_run["out"] / "summary.json").read_text())
    end = good_run["data"]["simulation"]["end_time_s"]
    assert summary["status"] == "ok"
    assert summary["error"] is None
    assert summary["versions"]["numpy"] == metadata.version("numpy")
    assert summary["versions"]["exudyn"] == metadata.version("exudyn")
    assert summary["cpu_time_s"] > 0 and summary["wall_time_s"] > 0
    assert summary["simulated_time_s"] == pytest.approx(end, abs=1e-12)
    assert summary["steps"] == round(end / good_run["data"]["simulation"]["communication_step_s"])
    h = good_run["data"]["simulation"]["communication_step_s"]
    assert 0 <= summary["first_step_cpu_time_s"] <= summary["cpu_time_s"]
    # cpu/sim covers the stepping after the first step (set-up, compilation) and before the outputs
    stepping_cpu = summary["cpu_per_sim"] * (summary["simulated_time_s"] - h)
    assert 0 < stepping_cpu <= summary["cpu_time_s"] - summary["first_step_cpu_time_s"] + 1e-9
    assert summary["config"] == good_run["data"]
    df = pd.read_csv(good_run["out"] / "timeseries.csv")
    assert set(summary["wheels"]) == {"front", "rear"}
    for wheel, stats in summary["wheels"].items():
        assert stats["contact"] == "bekker"
        assert math.isfinite(stats["mean_sinkage_m"]) and stats["mean_sinkage_m"] > 0
        assert math.isfinite(stats["mean_slip"])
        # the means are over the recorded rows
        assert stats["mean_sinkage_m"] == pytest.approx(df[f"{wheel}.sinkage_m"].mean(), rel=1e-8)
        assert stats["mean_slip"] == pytest.approx(df[f"{wheel}.slip"].mean(), rel=1e-8, abs=1e-12)


# -- run: a wheel leaves the terrain --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def off_terrain_run(tmp_path_factory, example):
    directory = tmp_path_factory.mktemp("off_terrain")
    data = short_scenario(example, end_time_s=10.0)
    data["terrain"] = {"type": "flat", "x_range_m": [0.0, 1.0], "y_range_m": [-0.2, 0.2], "spacing_m": 0.01,
                       "soil": {"preset": "paper_table1"}}
    data["rover"]["start_x_m"] = 0.5
    write(directory, "off.yaml", data)
    proc = cosim(directory, "run", "off.yaml", "--out", "results", "--quiet")
    return {"proc": proc, "data": data, "out": directory / "results"}


def _failure_time(line: str) -> float:
    match = re.search(r"\bt=([0-9.eE+-]+) s", line)
    assert match, line
    return float(match.group(1))


def test_wheel_leaving_terrain_exit_3(off_terrain_run):
    line = assert_one_line_error(off_terrain_run["proc"], 3, "off.yaml", "'front'", "left the terrain", "t=")
    assert 0.5 < _failure_time(line) < 10.0


def test_wheel_leaving_terrain_keeps_results(off_terrain_run):
    t_fail = _failure_time(off_terrain_run["proc"].stderr)
    sim = off_terrain_run["data"]["simulation"]
    h, every = sim["communication_step_s"], sim["record_every_steps"]
    t = pd.read_csv(off_terrain_run["out"] / "timeseries.csv")["time_s"].to_numpy()
    assert t[-1] > 0.5
    assert t_fail - every * h - 1e-9 <= t[-1] < t_fail
    np.testing.assert_allclose(t, np.arange(len(t)) * every * h, rtol=0, atol=1e-12)
    summary = json.loads((off_terrain_run["out"] / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert "'front'" in summary["error"] and "left the terrain" in summary["error"]
    assert off_terrain_run["proc"].stderr.strip().endswith(summary["error"])
    assert summary["simulated_time_s"] == pytest.approx(t_fail, abs=1e-6)


# -- files that cannot be read ------------------------------------------------------------------------------
def test_missing_scenario_file(tmp_path):
    assert_one_line_error(cosim(tmp_path, "validate", "nowhere.yaml"), 2, "nowhere.yaml", "not found")
    assert_one_line_error(cosim(tmp_path, "run", "nowhere.yaml"), 2, "nowhere.yaml", "not found")


@pytest.mark.parametrize("content", [
    pytest.param(b"simulation: [1, 2\n", id="unclosed-list"),
    pytest.param(b"simulation: end_time_s: 1\n", id="nested-colon"),
    pytest.param(b"\tsimulation: {}\n", id="tab"),
    pytest.param(b"name: \"unterminated\n", id="unterminated-string"),
    pytest.param(b"name: &a x\ndescription: *b\n", id="undefined-alias"),
    pytest.param(b"name: x\x01\n", id="control-character"),
    pytest.param(b"\xff\xfe\x00binary\x00", id="not-utf8"),
])
def test_invalid_yaml(tmp_path, content):
    (tmp_path / "broken.yaml").write_bytes(content)
    assert_one_line_error(cosim(tmp_path, "validate", "broken.yaml"), 2, "broken.yaml", "not valid YAML")


def test_out_is_an_existing_file(tmp_path, example):
    write(tmp_path, "good.yaml", short_scenario(example))
    (tmp_path / "taken").write_text("not a directory")
    assert_one_line_error(cosim(tmp_path, "run", "good.yaml", "--out", "taken", "--quiet"), 2, "taken")


def test_duplicate_yaml_key_is_refused(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("name: a\nname: b\n")
    proc = cosim(tmp_path, "validate", str(path))
    assert_one_line_error(proc, 2, "duplicate key 'name'", "line 2")


@pytest.mark.parametrize("command", ["validate", "run"])
def test_wheel_starting_off_the_terrain_is_bad_input(tmp_path, example, command):
    data = short_scenario(example)
    data["rover"]["start_x_m"] = 3.9  # front wheel mount +0.25 m -> x = 4.15 m > 4 m
    proc = cosim(tmp_path, command, str(write(tmp_path, "off.yaml", data)))
    assert_one_line_error(proc, 2, "rover.wheels[0].mount_position_m", "'front'", "outside the terrain")
