"""Step cost of this working tree against a baseline revision, side by side in one run.

Usage: python benchmarks/bench_revisions.py [--baseline REV | --baseline-dir DIR] [--repeats N] [--end-time S]
[--cases NAME ...] [--json PATH] [--no-build-fmus]

For each case (the MBS floor, Bekker-Bekker, SCM-Bekker, SCM-SCM, penalty, the FMI 3 Bekker FMU) it runs
``--repeats`` times in each tree, alternating baseline and current (the order swapped every repeat, so that
machine noise hits both alike), a fresh ``python -c`` in that tree (cwd and PYTHONPATH) that builds the example
through the tree's own Python API and reports the CPU time per macro step of the stepping only: a short warm-up
run first in the same process (numba compilation or cache loading, first contact), then the timed run from its
step 100 to its last step. Prints and (``--json``) writes the medians, their spread (min-max), the ratio of
the medians current / baseline with a verdict against the 5 % bound, the ratios of the runs made back to back
(their median and spread: a shared machine's load drifts, and these pairs see nearly the same load), the
machine and both revisions.
The baseline is a temporary ``git worktree add --detach`` of REV (removed afterwards, also after an error or
Ctrl-C) unless ``--baseline-dir`` names a checkout to use as it is. A case that fails in a tree is reported
with its one-line error. The FMU case needs fmus/build/bekker_contact.fmu in each tree: built there with the
tree's own FMU builder when missing (skipped with a note under ``--no-build-fmus`` or without a C compiler).
Exit status 1 when a case is more than 5 % slower or failed in a tree, else 0.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The last commit before contract v2: the pre-change figures the bound refers to.
DEFAULT_BASELINE = "90d3d96"
BOUND = 1.05  # no step cost more than 5 % above the pre-change figure
OK = "ok (within 5 %)"
FMU_FILE = Path("fmus") / "build" / "bekker_contact.fmu"


@dataclass(frozen=True)
class Case:
    name: str
    example: str  # relative to the tree's root
    contact: dict | None = None  # replaces every wheel's contact
    held: bool = False  # rover.fixed_chassis, where the tree supports it
    needs_fmu: bool = False


CASES = (
    Case("MBS floor", "examples/paper_rover.yaml", {"type": "none"}, held=True),
    Case("Bekker-Bekker", "examples/paper_rover.yaml"),
    Case("SCM-Bekker", "examples/scm_bekker.yaml"),
    Case("SCM-SCM", "examples/scm_scm.yaml"),
    Case("penalty", "examples/tiers/penalty.yaml"),
    Case("FMU Bekker (FMI 3)", "examples/fmu/bekker_fmu3.yaml", needs_fmu=True),
)

# Run in a fresh interpreter with cwd = the tree measured; argv[1] is the case as JSON. Prints one JSON line.
MEASURE = r'''
import copy, importlib, inspect, json, sys, tempfile, time
from pathlib import Path
import yaml

ROOT = Path.cwd().resolve()
PACKAGES = ("cosim", "cosim_app", "contact_slaves", "master")


class StepTimer:
    """CPU time between the observations of macro steps ``first`` and ``last``."""
    def __init__(self, first, last):
        self.first, self.last, self.cpu = first, last, {}

    def on_step(self, n, t_s, states, results, master):
        if n == self.first or n == self.last:
            self.cpu[n] = time.process_time()

    def close(self, error):
        pass


def application():
    # the YAML application moved from cosim/ to cosim_app/ after the baseline
    app = "cosim_app" if (ROOT / "cosim_app" / "__init__.py").is_file() else "cosim"
    return importlib.import_module(app + ".config"), importlib.import_module(app + ".scenario")


def parse(config, data, path):
    if "slave_types" in inspect.signature(config.parse_scenario).parameters:  # the baseline's registry
        from contact_slaves import SLAVE_TYPES
        return config.parse_scenario(data, SLAVE_TYPES, path.parent, path.stem)
    return config.parse_scenario(data, path.parent, path.stem)  # the tree finds its tiers itself


def scenario_data(case, end_time_s):
    data = yaml.safe_load((ROOT / case["example"]).read_text())
    data["simulation"]["end_time_s"] = end_time_s
    if case["contact"] is not None:
        data["rover"].setdefault("wheel_defaults", {})["contact"] = case["contact"]
        for wheel in data["rover"].get("wheels", []):
            wheel.pop("contact", None)
    if case["held"]:
        data["rover"]["fixed_chassis"] = True
    return data


def scenario(config, case, end_time_s):
    path = ROOT / case["example"]
    data = scenario_data(case, end_time_s)
    try:
        return parse(config, copy.deepcopy(data), path), True
    except Exception as exc:  # a tree without a held chassis: zero wrenches on a free rover instead
        if not case["held"] or "fixed_chassis" not in str(exc):
            raise
        data["rover"].pop("fixed_chassis")
        return parse(config, data, path), False


def foreign_modules():
    return [f"{name} from {module.__file__}" for name, module in sorted(sys.modules.items())
            if name.split(".")[0] in PACKAGES and getattr(module, "__file__", None)
            and not Path(module.__file__).resolve().is_relative_to(ROOT)]


def measure(case):
    config, scenario_module = application()
    skip = case["skip_steps"]
    with tempfile.TemporaryDirectory() as tmp:
        warm, _ = scenario(config, case, case["warm_up_s"])
        scenario_module.run_scenario(warm, Path(tmp) / "warm", progress=False)
        timed, held = scenario(config, case, case["end_time_s"])
        n_steps = timed.simulation.n_steps
        if n_steps <= skip:
            raise ValueError(f"{n_steps} steps: --end-time must give more than the {skip} skipped steps")
        timer = StepTimer(skip, n_steps)
        summary = scenario_module.run_scenario(timed, Path(tmp) / "run", progress=False, extra_observers=[timer])
    if summary.get("status") != "ok":
        raise RuntimeError(f"run {summary.get('status')}: {summary.get('error')}")
    foreign = foreign_modules()
    if foreign:
        raise RuntimeError(f"not the tree's code: {foreign[0]}")
    steps = n_steps - skip
    return {"us_per_step": (timer.cpu[n_steps] - timer.cpu[skip]) / steps * 1e6, "timed_steps": steps,
            "held_chassis": held}


try:
    print(json.dumps(measure(json.loads(sys.argv[1]))))
except BaseException as exc:
    print(json.dumps({"error": f"{type(exc).__name__}: {exc}".splitlines()[0]}))
    sys.exit(1)
'''

BUILD_FMUS = r'''
import importlib
from pathlib import Path
app = "cosim_app" if Path("cosim_app/__init__.py").is_file() else "cosim"
build = importlib.import_module(app + ".fmu_build")
build.find_compiler()
build.build_all(build.FMU_SOURCES / "build")
'''


@dataclass
class Tree:
    label: str  # "baseline" or "current"
    root: Path
    revision: str
    runs: dict = field(default_factory=dict)  # case name -> list of us per step
    failures: dict = field(default_factory=dict)  # case name -> why it has no figures (one line)
    notes: dict = field(default_factory=dict)  # case name -> what differs in how it was measured


def git(root: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                          check=True).stdout.strip()


def describe(root: Path) -> str:
    """Short commit, subject start, and whether tracked files differ from it."""
    try:
        line = git(root, "log", "-1", "--format=%h %s")
        dirty = git(root, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.CalledProcessError) as exc:
        return f"unknown revision (git: {type(exc).__name__})"
    line = line if len(line) <= 72 else line[:69] + "..."
    return line + (" + uncommitted changes" if dirty else "")


def tree_env(root: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("PYTHONSTARTUP", None)
    return env


def run_case(tree: Tree, case: Case, args) -> None:
    spec = {"example": case.example, "contact": case.contact, "held": case.held, "end_time_s": args.end_time,
            "warm_up_s": args.warm_up, "skip_steps": args.skip_steps}
    proc = subprocess.run([sys.executable, "-c", MEASURE, json.dumps(spec)], cwd=tree.root, env=tree_env(tree.root),
                          capture_output=True, text=True)
    result = last_json_line(proc.stdout)
    if proc.returncode == 0 and result and "us_per_step" in result:
        tree.runs.setdefault(case.name, []).append(result["us_per_step"])
        if case.held and not result["held_chassis"]:
            tree.notes[case.name] = f"{tree.label}: no held chassis in this tree (zero wrenches, free rover)"
        return
    if result and "error" in result:
        message = result["error"]
    else:
        lines = (proc.stderr or proc.stdout or f"exit status {proc.returncode}").strip().splitlines()
        message = lines[-1] if lines else f"exit status {proc.returncode}"
    tree.failures[case.name] = f"failed in {tree.label}: {message}"


def last_json_line(text: str):
    for line in reversed(text.strip().splitlines()):
        try:
            return json.loads(line)
        except ValueError:
            continue
    return None


def ensure_fmu(tree: Tree, build: bool) -> str | None:
    """None when the tree has the FMU (building it if allowed), else why the FMU case is skipped."""
    if (tree.root / FMU_FILE).is_file():
        return None
    if not build:
        return f"skipped: no {FMU_FILE} in {tree.label} (--no-build-fmus)"
    proc = subprocess.run([sys.executable, "-c", BUILD_FMUS], cwd=tree.root, env=tree_env(tree.root),
                          capture_output=True, text=True)
    if proc.returncode != 0 or not (tree.root / FMU_FILE).is_file():
        lines = (proc.stderr or "no FMU written").strip().splitlines()
        return f"skipped: {FMU_FILE} could not be built in {tree.label} ({lines[-1] if lines else 'no FMU written'})"
    return None


def measure_all(trees: list[Tree], cases: list[Case], args) -> None:
    for case in cases:
        if case.needs_fmu:
            for tree in trees:
                note = ensure_fmu(tree, args.build_fmus)
                if note:
                    tree.failures[case.name] = note
    for repeat in range(args.repeats):
        order = trees if repeat % 2 == 0 else trees[::-1]
        for case in cases:
            for tree in order:
                if case.name in tree.failures:
                    continue  # a failure repeats itself; one line of it is enough
                run_case(tree, case, args)
                print(f"  repeat {repeat + 1}/{args.repeats} {case.name:<20} {tree.label:<8} "
                      f"{_last(tree, case)}", file=sys.stderr, flush=True)


def _last(tree: Tree, case: Case) -> str:
    if case.name in tree.failures:
        return tree.failures[case.name]
    return f"{tree.runs[case.name][-1]:.1f} us/step"


def figures(runs: list[float] | None) -> dict | None:
    if not runs:
        return None
    return {"median_us": statistics.median(runs), "min_us": min(runs), "max_us": max(runs), "runs_us": runs}


def verdict(base: dict | None, current: dict | None, failures: list[str]) -> tuple[float | None, str]:
    if failures or base is None or current is None:
        return None, "; ".join(failures) or "no figures"
    ratio = current["median_us"] / base["median_us"]
    return ratio, (OK if ratio <= BOUND else ">5 % slower")


def paired_ratios(base_runs: list[float] | None, current_runs: list[float] | None) -> dict | None:
    """current / baseline of the runs made back to back in each repeat: the machine's load drifts over a
    run, so these ratios scatter less than the runs themselves."""
    ratios = [c / b for b, c in zip(base_runs or [], current_runs or [])]
    if not ratios:
        return None
    return {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios), "runs": ratios}


def report(trees: list[Tree], cases: list[Case], args, load_at_start) -> dict:
    baseline, current = trees
    rows = []
    for case in cases:
        base, cur = figures(baseline.runs.get(case.name)), figures(current.runs.get(case.name))
        failures = [t.failures[case.name] for t in trees if case.name in t.failures]
        ratio, word = verdict(base, cur, failures)
        rows.append({"case": case.name, "example": case.example, "baseline": base, "current": cur,
                     "ratio": ratio, "paired_ratio": paired_ratios(baseline.runs.get(case.name),
                                                                   current.runs.get(case.name)),
                     "verdict": word, "notes": [t.notes[case.name] for t in trees
                                                                 if case.name in t.notes]})
    return {"machine": machine(), "load_average_1_5_15_min": {"start": load_at_start, "end": load_average()},
            "baseline": {"root": str(baseline.root), "revision": baseline.revision},
            "current": {"root": str(current.root), "revision": current.revision},
            "end_time_s": args.end_time, "warm_up_s": args.warm_up, "skip_steps": args.skip_steps,
            "repeats": args.repeats, "bound": BOUND, "cases": rows}


def machine() -> dict:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version()}


def load_average() -> list[float] | None:
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def print_table(result: dict) -> None:
    m = result["machine"]
    load = result["load_average_1_5_15_min"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, {m['platform']}, Python {m['python']}"
          + (f"; load average (1 min) {load['start'][0]:.1f} at the start, {load['end'][0]:.1f} at the end"
             if load["start"] and load["end"] else ""))
    print(f"baseline: {result['baseline']['revision']} ({result['baseline']['root']})")
    print(f"current:  {result['current']['revision']} ({result['current']['root']})")
    print(f"cpu time per macro step, median of {result['repeats']} interleaved runs of {result['end_time_s']:g} s "
          f"simulated each (timed from step {result['skip_steps']}, after a {result['warm_up_s']:g} s warm-up run)")
    print("ratio: of the medians (the verdict's); paired: median (min-max) of the ratios of the runs made back "
          "to back")
    header = (f"{'case':<19} {'baseline us/step':>22} {'current us/step':>22} {'ratio':>6} {'paired':>19}  "
              f"verdict")
    print(header)
    print("-" * len(header))
    for row in result["cases"]:
        ratio = f"{row['ratio']:.3f}" if row["ratio"] is not None else "-"
        paired = row["paired_ratio"]
        paired = f"{paired['median']:.2f} ({paired['min']:.2f}-{paired['max']:.2f})" if paired else "-"
        print(f"{row['case']:<19} {_cell(row['baseline']):>22} {_cell(row['current']):>22} {ratio:>6} "
              f"{paired:>19}  {row['verdict']}")
        for note in row["notes"]:
            print(f"{'':<20} note: {note}")


def _cell(fig: dict | None) -> str:
    if fig is None:
        return "-"
    return f"{fig['median_us']:.0f} ({fig['min_us']:.0f}-{fig['max_us']:.0f})"


class BaselineTree:
    """The baseline checkout: ``--baseline-dir`` as it is, or a temporary detached worktree of the revision."""

    def __init__(self, revision: str, directory: Path | None):
        self.revision, self.directory, self.temporary = revision, directory, None

    def __enter__(self) -> Path:
        if self.directory is not None:
            return self.directory.resolve()
        self.temporary = Path(tempfile.mkdtemp(prefix="bench_baseline_"))
        try:
            git(ROOT, "worktree", "add", "--detach", str(self.temporary), self.revision)
        except subprocess.CalledProcessError as exc:
            os.rmdir(self.temporary)
            self.temporary = None
            lines = (exc.stderr or "").strip().splitlines()
            raise SystemExit(f"bench_revisions: cannot check out --baseline {self.revision!r}: "
                             f"{lines[-1] if lines else exc}") from None
        return self.temporary

    def __exit__(self, *exc_info) -> None:
        if self.temporary is not None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(self.temporary)],
                           capture_output=True)
            subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True)


def _terminate(signum, frame):
    raise KeyboardInterrupt  # so that the temporary worktree is removed on SIGTERM too


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=DEFAULT_BASELINE,
                        help=f"revision measured against (default {DEFAULT_BASELINE}: before contract v2)")
    parser.add_argument("--baseline-dir", type=Path, help="an existing checkout to use as the baseline")
    parser.add_argument("--current-dir", type=Path, default=ROOT, help="the tree measured (default: this one)")
    parser.add_argument("--repeats", type=int, default=5, help="runs per case and tree (default 5)")
    parser.add_argument("--end-time", type=float, default=3.0, help="simulated seconds per run (default 3)")
    parser.add_argument("--warm-up", type=float, default=0.2, help="simulated seconds of the warm-up run")
    parser.add_argument("--skip-steps", type=int, default=100, help="first steps of the timed run not timed")
    parser.add_argument("--cases", nargs="+", metavar="NAME", help="only the cases whose name contains NAME")
    parser.add_argument("--json", type=Path, help="also write the figures and every run to this file")
    parser.add_argument("--no-build-fmus", dest="build_fmus", action="store_false",
                        help="skip the FMU case in a tree without fmus/build instead of building it there")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.end_time <= 0 or args.warm_up <= 0 or args.skip_steps < 0:
        parser.error("--repeats must be >= 1, --end-time and --warm-up > 0, --skip-steps >= 0")
    return args


def selected_cases(names) -> list[Case]:
    if not names:
        return list(CASES)
    cases = [c for c in CASES if any(n.lower() in c.name.lower() for n in names)]
    if not cases:
        raise SystemExit(f"bench_revisions: --cases {' '.join(names)} matches none of: "
                         f"{', '.join(c.name for c in CASES)}")
    return cases


def main(argv=None) -> int:
    args = parse_args(argv)
    cases = selected_cases(args.cases)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        with BaselineTree(args.baseline, args.baseline_dir) as baseline_root:
            current_root = args.current_dir.resolve()
            trees = [Tree("baseline", baseline_root, describe(baseline_root)),
                     Tree("current", current_root, describe(current_root))]
            load_at_start = load_average()
            measure_all(trees, cases, args)
            result = report(trees, cases, args, load_at_start)
    except KeyboardInterrupt:
        print("bench_revisions: interrupted, nothing measured is reported (a temporary worktree was removed)",
              file=sys.stderr)
        return 130
    print_table(result)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 1 if any(row["verdict"] != OK and not row["verdict"].startswith("skipped")
                    for row in result["cases"]) else 0


if __name__ == "__main__":
    sys.exit(main())
