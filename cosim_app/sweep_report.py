"""A sweep folder's own files: the table (cosim_app.sweep_results), the plots and sweep.json."""
from __future__ import annotations

import json
from pathlib import Path

from .sweep_results import table_rows, write_table

SWEEP_JSON = "sweep.json"


def write_sweep_results(run, spec, out: Path) -> list[str]:
    """sweep.csv (and .parquet), the plots and sweep.json from every case's record; the names written."""
    out = Path(out)
    rows = table_rows(run)
    written = write_table(rows, out)
    facts = {"base": str(spec.base), "varied": spec.varied_paths(), "cases": len(run.cases),
             "distinct_cases": len({c.case_id for c in run.cases}), "skipped": run.skipped, "ran": run.ran,
             "wall_time_s": run.wall_time_s, "cluster": run.cluster, "interrupted": run.interrupted,
             "statuses": {c.case_id: (run.records.get(c.case_id) or {}).get("status", "not_run") for c in run.cases},
             "tables": written}
    (out / SWEEP_JSON).write_text(json.dumps(facts, indent=2, default=float))
    return written + [SWEEP_JSON]
