"""A diverging master solve (a contact far too stiff for the step): one line naming the wheel, its tier, the
time and the likely remedy; Exudyn's console banner goes to run.log, not to stdout; exit 3, results kept."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

ROOT = Path(__file__).parents[1]


@pytest.fixture(scope="module")
def diverged(tmp_path_factory):
    """The penalty example with k = 1e9 N/m at h = 0.01 s: Newton fails in the second step (t = 0.02 s)."""
    data = yaml.safe_load((ROOT / "examples" / "tiers" / "penalty.yaml").read_text())
    data["simulation"].update(end_time_s=0.5, communication_step_s=0.01, record_every_steps=1)
    data["rover"]["wheel_defaults"]["contact"]["stiffness_N_per_m"] = 1.0e9
    folder = tmp_path_factory.mktemp("divergence")
    (folder / "stiff.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    proc = subprocess.run([sys.executable, "-m", "cosim_app.cli", "run", "stiff.yaml", "--out", "out", "--quiet"],
                          cwd=folder, capture_output=True, text=True, timeout=120)
    return proc, folder / "out"


def test_exit_3_with_one_line_naming_wheel_tier_time_and_remedy(diverged):
    proc, _ = diverged
    assert proc.returncode == 3, (proc.stdout, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    for fragment in ("error: stiff.yaml: Exudyn solver failed at t=0.02 s", "(penalty)",
                     "too stiff for the step h = 0.01 s", "stiffness_N_per_m", "simulation.communication_step_s"):
        assert fragment in line, (fragment, line)
    assert "wheel 'front'" in line or "wheel 'rear'" in line, line


def test_named_wheel_carried_the_largest_contact_force(diverged):
    proc, out = diverged
    last = pd.read_csv(out / "timeseries.csv").iloc[-1]
    force = {w: sum(last[f"{w}.force_{c}_N"] ** 2 for c in "xyz") ** 0.5 for w in ("front", "rear")}
    largest = max(force, key=force.get)
    assert f"wheel '{largest}' (penalty): {force[largest]:.3g} N" in proc.stderr, (force, proc.stderr)


def test_exudyn_banner_goes_to_the_log_not_stdout(diverged):
    proc, out = diverged
    assert "SOLVER FAILED" not in proc.stdout and "****" not in proc.stdout, proc.stdout
    log = (out / "run.log").read_text()
    assert "Exudyn said: DYNAMIC SOLVER FAILED" in log, log


def test_summary_records_the_failure(diverged):
    proc, out = diverged
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["error"] in proc.stderr and "too stiff" in summary["error"]
    assert summary["simulated_time_s"] == pytest.approx(0.02)
