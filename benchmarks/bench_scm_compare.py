"""Compare the SCM benchmark's figures of two commits, interleaved in one run (issue: SCM cost regression).

Runs benchmarks/bench_scm.py (this checkout's) against the code of OLD and of NEW alternately, ``--rounds``
times each (the order flips every round: old-new, new-old, ...), one fresh process per run, and reports the
medians over all runs of: one SCM wheel's CPU per step on the 4 m and 40 m terrains, and cpu/sim of
SCM-SCM, SCM-Bekker, Bekker-Bekker and the MBS floor, with the ratio new/old (``--limit``: the largest
ratio accepted, default 1.30). Each tree is run once before measuring so that numba's on-disk cache is
filled (bench_scm.py also warms up in-process, so compilation is never timed).

OLD and NEW are git revisions (checked out as temporary worktrees, removed afterwards) or directories of a
checkout; NEW defaults to this checkout as it is (uncommitted changes included).
``--wheel-only``: only the one-wheel figures (no rover runs).
Usage: python benchmarks/bench_scm_compare.py b77219d [d62887d] [--rounds 5] [--sim-time 10] [--wheel-only]
[--json out.json]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench_scm.py"
WHEEL = ("4m", "40m")
ROVER = ("SCM-SCM", "SCM-Bekker", "Bekker-Bekker", "MBS floor")


def checkout(spec: str, scratch: Path, name: str, worktrees: list[Path]) -> Path:
    """A directory with the code of ``spec``: the directory itself, or a new worktree of the revision."""
    if Path(spec).is_dir():
        return Path(spec).resolve()
    path = scratch / name
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet", str(path), spec], check=True)
    worktrees.append(path)
    return path


def bench(tree: Path, out: Path, extra: list[str]) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([sys.executable, str(BENCH), "--tree", str(tree), "--json", str(out), *extra], cwd=tree, env=env,
                   check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())


def pooled(reports: list[dict]) -> dict[str, list[float]]:
    values = {f"wheel {k}": [v for r in reports for v in r["wheel_step_us_runs"][k]] for k in WHEEL}
    values.update({k: [v for r in reports for v in r["cpu_per_sim_runs"][k]] for k in ROVER
                   if k in reports[0]["cpu_per_sim_runs"]})
    return values


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", help="git revision or checkout directory")
    parser.add_argument("new", nargs="?", default=str(ROOT), help="git revision or directory (default: this checkout)")
    parser.add_argument("--rounds", type=int, default=5, help="runs per tree (interleaved)")
    parser.add_argument("--repeats", type=int, default=1, help="bench_scm.py --repeats per run")
    parser.add_argument("--sim-time", type=float, default=10.0)
    parser.add_argument("--wheel-steps", type=int, default=4000)
    parser.add_argument("--limit", type=float, default=1.30, help="largest accepted ratio new/old")
    parser.add_argument("--json", type=Path, help="write the medians, ratios and every run to this file")
    parser.add_argument("--wheel-only", action="store_true", help="only the one-wheel figures, no rover runs")
    args = parser.parse_args(argv)
    only = ["--wheel-only"] if args.wheel_only else []
    extra = ["--repeats", str(args.repeats), "--sim-time", str(args.sim_time), "--wheel-steps", str(args.wheel_steps),
             *only]

    scratch = Path(tempfile.mkdtemp(prefix="scm_compare_"))
    worktrees: list[Path] = []
    try:
        trees = {name: checkout(spec, scratch, name, worktrees) for name, spec in (("old", args.old), ("new", args.new))}
        for name, tree in trees.items():  # numba compilation into the tree's cache, not measured
            bench(tree, scratch / f"warm_{name}.json",
                  ["--repeats", "1", "--sim-time", "0.01", "--wheel-steps", "10", *only])
        reports = {"old": [], "new": []}
        for i in range(args.rounds):
            for name in (("old", "new") if i % 2 == 0 else ("new", "old")):
                reports[name].append(bench(trees[name], scratch / f"{name}{i}.json", extra))
                rover = reports[name][-1]["cpu_per_sim"]
                print(f"round {i + 1}/{args.rounds} {name}: "
                      f"{reports[name][-1]['wheel_step_us']['4m']:.1f} us/step"
                      + (f", SCM-SCM {rover['SCM-SCM']:.4f}" if rover else ""), flush=True)
    finally:
        for path in worktrees:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(path)], check=False)
        shutil.rmtree(scratch, ignore_errors=True)

    runs = {name: pooled(group) for name, group in reports.items()}
    medians = {name: {k: statistics.median(v) for k, v in values.items()} for name, values in runs.items()}
    ratios = {k: medians["new"][k] / medians["old"][k] for k in medians["old"]}
    commits = {name: group[0]["commit"] for name, group in reports.items()}
    print(f"old {args.old} ({commits['old']}), new {args.new} ({commits['new']}); medians of "
          f"{len(runs['old']['wheel 4m'])} interleaved runs each")
    print(f"{'figure':<22}{'old':>10}{'new':>10}{'new/old':>9}")
    for k in medians["old"]:
        unit = "us/step" if k.startswith("wheel") else "cpu/sim"
        flag = "  over the limit" if ratios[k] > args.limit else ""
        print(f"{k + ' ' + unit:<22}{medians['old'][k]:>10.4g}{medians['new'][k]:>10.4g}{ratios[k]:>9.3f}{flag}")
    nodes = {name: group[0]["wheel_contact_nodes"] for name, group in reports.items()}
    print(f"one-wheel contact nodes (median per step): old {nodes['old']:.0f}, new {nodes['new']:.0f}")
    if args.json:
        args.json.write_text(json.dumps({"old": args.old, "new": args.new, "commits": commits, "medians": medians,
                                         "ratios": ratios, "runs": runs, "limit": args.limit,
                                         "reports": reports}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
