"""A sweep's results: each case's summary figures (on the worker) and the table of all cases (on the client).

Figures of a rover scenario case, from its summary.json and timeseries.csv, over the **steady window**: the
last quarter of the simulated time (the start-up transient left out; for a case that stopped early, of the
part it ran):

* ``speed_m_per_s`` — the chassis' displacement over the window divided by its duration; negative if it
  went backwards (towards -x: slid down a slope);
* ``rolling_speed_m_per_s`` — the wheels' mean rim speed omega R over the window;
* ``stalled`` — the chassis made less than ``STALL_FRACTION`` of the rolling speed (the experiment's
  climbing criterion, cosim_app.experiment.CLIMB_FRACTION); None if the wheels did not turn;
* per wheel ``<wheel>.contact``, and the window means of ``<wheel>.slip``, ``<wheel>.sinkage_m`` and
  ``<wheel>.wheel_load_N`` (the columns of timeseries.csv);
* ``distance_m`` (the chassis' x travel over the whole run), ``simulated_time_s``, ``cpu_per_sim``
  (summary.json: cpu time of the stepping per simulated second).
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .experiment import CLIMB_FRACTION

STALL_FRACTION = CLIMB_FRACTION
WINDOW_FRACTION = 0.25  # the steady window: the last quarter of the simulated time
TABLE_CSV = "sweep.csv"
TABLE_PARQUET = "sweep.parquet"
CASE_COLUMNS = ("case", "case_id", "status", "error")  # first in the table; then the varied values, the figures


# -- figures (on the worker) -----------------------------------------------------------------------------
def case_figures(task, run_dir: Path, result) -> list[dict]:
    """The case's rows of figures: one for a scenario (or experiment), one per run point for a rig."""
    return FIGURES[task.kind](task, Path(run_dir), result)


def scenario_figures(task, run_dir: Path, result) -> list[dict]:
    from .config import parse_scenario
    from .plots import Timeseries

    if not (run_dir / "timeseries.csv").is_file():
        return []  # stopped before the first step (bad input, a wheel off the terrain)
    summary = json.loads((run_dir / "summary.json").read_text())
    base = Path(task.base_file)
    radii = {w.wheel_id: w.geometry["radius_m"] for w in parse_scenario(task.data, base.parent, base.stem).wheels}
    series = Timeseries(run_dir / "timeseries.csv")
    t = series["time_s"]
    window = t >= t[-1] - WINDOW_FRACTION * (t[-1] - t[0])
    tw = t[window]
    duration = tw[-1] - tw[0]
    displacement = np.array([series[f"chassis.{c}_m"][window][-1] - series[f"chassis.{c}_m"][window][0]
                             for c in "xyz"])
    speed = math.copysign(float(np.linalg.norm(displacement)), displacement[0]) / duration if duration > 0 else None
    rolling = float(np.mean([np.mean(np.abs(series[f"{w}.spin_rad_per_s"][window])) * r for w, r in radii.items()]))
    row = {"speed_m_per_s": speed, "rolling_speed_m_per_s": rolling,
           "stalled": (speed < STALL_FRACTION * rolling) if speed is not None and rolling > 0 else None,
           "window_start_s": float(tw[0]), "window_end_s": float(tw[-1]),
           "distance_m": (summary.get("motion") or {}).get("chassis_distance_m"),
           "simulated_time_s": summary.get("simulated_time_s"), "cpu_per_sim": summary.get("cpu_per_sim")}
    for wheel_id, stats in summary["wheels"].items():
        row[f"{wheel_id}.contact"] = stats["contact"]
        for quantity in ("slip", "sinkage_m", "wheel_load_N"):
            values = series[f"{wheel_id}.{quantity}"][window]
            row[f"{wheel_id}.{quantity}"] = float(np.nanmean(values)) if np.isfinite(values).any() else None
    return [row]


def rig_figures(task, run_dir: Path, result) -> list[dict]:
    """One row per rig run point and pass: rig.csv's columns."""
    path = run_dir / "rig.csv"
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(f)]


def experiment_figures(task, run_dir: Path, result) -> list[dict]:
    """cpu/sim per setup and every table row's value normalised by the reference setup (report.json)."""
    path = run_dir / "report.json"
    if not path.is_file():
        return []
    report = json.loads(path.read_text())
    row = {f"{setup}.cpu_per_sim": cost for setup, cost in report["costs_cpu_per_sim"].items()}
    for entry in report["table"]:
        for setup, comparison in (entry.get("compared") or {}).items():
            row[f"{entry['phase']}.{entry['wheel']}.{entry['quantity']}.{setup}.normalised"] = comparison.get("normalised")
    return [row]


FIGURES = {"scenario": scenario_figures, "rig": rig_figures, "experiment": experiment_figures}


def _number(text: str):
    try:
        return float(text)
    except ValueError:
        return text


# -- the table (on the client) ---------------------------------------------------------------------------
def table_rows(run) -> list[dict]:
    """One row per case (per case and rig point): its number, id, status and error, the varied values, the figures."""
    rows = []
    for case in run.cases:
        record = run.records.get(case.case_id)
        base = {"case": case.index, "case_id": case.case_id,
                "status": record["status"] if record else "not_run", "error": record["error"] if record else None,
                **{path: _cell(value) for path, value in case.parameters.items()}}
        figures = (record or {}).get("figures") or [{}]
        rows += [{**base, **f, "wall_time_s": record.get("wall_time_s") if record else None} for f in figures]
    return rows


def _cell(value):
    """A varied value for a table cell: numbers and text as they are, anything else (a list, a mapping) as JSON."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return json.dumps(value)


def write_table(rows: list[dict], out: Path) -> list[str]:
    """sweep.csv, and sweep.parquet where pyarrow is installed; the names written."""
    columns = list(dict.fromkeys(k for row in rows for k in row))
    with open(out / TABLE_CSV, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    written = [TABLE_CSV]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.Table.from_pylist([{c: row.get(c) for c in columns} for row in rows])
    pq.write_table(table, out / TABLE_PARQUET)
    return written + [TABLE_PARQUET]
