"""The paper experiment, short variant: every report file, finite numbers, the robust orderings."""
import json
import math

import pytest

from cosim.experiment import load_experiment, run_experiment

from conftest import EXAMPLES


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    experiment = load_experiment(EXAMPLES / "experiment" / "paper_experiment.yaml")
    out = tmp_path_factory.mktemp("experiment")
    # short: 12 s of simulated time, the leading wheel reaches the slope and the windows are filled
    result = run_experiment(experiment, out, end_time_s=12.0, progress=False)
    return experiment, out, result


def test_every_report_file_exists(report):
    experiment, out, _ = report
    for name in ("report.md", "table.md", "table.csv", "report.json", "fig_front_wheel.png", "fig_rear_wheel.png",
                 "fig_sinkage_velocity.png", "fig_cost.png", "fig_rut_scm_scm.png", "fig_rut_scm_bekker.png"):
        assert (out / name).stat().st_size > 200, name
    for setup in ("scm_scm", "bekker_bekker", "scm_bekker"):
        assert (out / setup / "timeseries.csv").exists() and (out / setup / "summary.json").exists()
    text = (out / "report.md").read_text()
    assert "(a)" in text and "(b)" in text and "(c)" in text and "0.80" in text and "0.67" in text


def test_every_number_is_finite(report):
    _, out, result = report
    for row in result["table"]:
        for key, value in row.items():
            if isinstance(value, float):
                assert math.isfinite(value), (row, key)
    for values in result["rms_rear"].values():
        assert all(math.isfinite(v) and v >= 0 for v in values.values())
    assert all(math.isfinite(v) and v > 0 for v in result["costs_cpu_per_sim"].values())
    json.loads((out / "report.json").read_text())


def test_robust_orderings(report):
    _, _, result = report
    costs = result["costs_cpu_per_sim"]
    # SCM costs several times a single-point wheel: these orderings have large margins
    assert costs["Bekker-Bekker"] < costs["SCM-Bekker"] < costs["SCM-SCM"]
    table = result["table"]
    flat_loads = [r for r in table if r["phase"] == "flat" and r["quantity"] == "wheel_load_N"]
    for row in flat_loads:  # every setup carries the same rover: wheel loads within 15 % of the reference
        for key, value in row.items():
            if key.endswith("_normalised"):
                assert 0.85 < value < 1.15, (row, key)
