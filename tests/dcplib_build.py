"""Programs built on DCPLib (the Modelica Association's DCP implementation) for the interoperability tests.

DCPLib comes from ``../shared/third_party/DCPLib`` beside the project (or ``$DCPLIB_SOURCE``), unmodified: it is
configured and installed with CMake into a cache folder keyed by a hash of its files, of the programs' sources and
of the compiler, and the programs are compiled against the installed headers there, once per key:

* ``contact_slave`` (tests/dcplib/contact_slave.cpp): a wheel contact slave on DCPLib's slave API, the penalty law
  of fmus/common/penalty_model.h;
* ``nrt_master`` (tests/dcplib/nrt_master.cpp): an NRT master on DCPLib's master API;
* ``pdu_bytes`` (tests/dcplib/pdu_bytes.cpp): every PDU type the project uses, built by DCPLib's PDU classes;
* ``example_master``: DCPLib's own ``example/master`` (SRT), compiled from its source unchanged.

Needs cmake, a C++17 compiler and the Debian packages libasio-dev, libxerces-c-dev and libzip-dev (DCPLib's
ORIGIN.md). ``python tests/dcplib_build.py`` builds everything (``.ci/run`` does, before the tests) and prints the
folder; the cache is ``$DCPLIB_CACHE`` or ``~/.cache/rover-cosim/dcplib``.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OWN_SOURCES = ROOT / "tests" / "dcplib"
PENALTY_LAW = ROOT / "fmus" / "common"
COMPILER_FLAGS = ("-std=c++17", "-O2", "-DDEBUG")  # DEBUG: as DCPLib's own CMakeLists builds it
# program: (sources, extra include folders, libraries)
PROGRAMS = {
    "contact_slave": ((OWN_SOURCES / "contact_slave.cpp",), (PENALTY_LAW,), ("-lxerces-c", "-lpthread")),
    "nrt_master": ((OWN_SOURCES / "nrt_master.cpp",), (), ("-lpthread",)),
    "pdu_bytes": ((OWN_SOURCES / "pdu_bytes.cpp",), (), ()),
    "example_master": (("example/master/src/Main.cpp",), ("example/master/src",), ("-lxerces-c", "-lpthread")),
}
DEBIAN_PACKAGES = ("libasio-dev", "libxerces-c-dev", "libzip-dev")


CONTACT_SLAVE_MAPPING = {  # contact_slave's Modelica frame_a variables on the contract (a type: dcp contact's keys)
    "inputs": {"position": [f"frame_a.r_0[{i}]" for i in (1, 2, 3)],
               "rotation": {"form": "world_to_body",
                            "variables": [f"frame_a.R.T[{i},{j}]" for i in (1, 2, 3) for j in (1, 2, 3)]},
               "velocity": [f"v_0[{i}]" for i in (1, 2, 3)],
               "angular_velocity": {"frame": "wheel", "variables": [f"frame_a.R.w[{i}]" for i in (1, 2, 3)]},
               "terrain_point": [f"terrain.point[{i}]" for i in (1, 2, 3)],
               "terrain_normal": [f"terrain.normal[{i}]" for i in (1, 2, 3)]},
    "outputs": {"force": {"frame": "wheel", "sign": "cut", "variables": [f"frame_a.f[{i}]" for i in (1, 2, 3)]},
                "torque": {"frame": "wheel", "sign": "cut", "variables": [f"frame_a.t[{i}]" for i in (1, 2, 3)]}},
    "diagnostics": {"sinkage_m": "sinkage", "slip": "slip", "wheel_load_N": "wheel_load",  # the penalty tier's order
                    "friction_force_N": "friction_force"},
}


class DcplibUnavailable(RuntimeError):
    """DCPLib or a program on it could not be built here; the message says why."""


def dcplib_source() -> Path:
    """$DCPLIB_SOURCE, else shared/third_party/DCPLib beside the project or beside a folder above it."""
    if "DCPLIB_SOURCE" in os.environ:
        return Path(os.environ["DCPLIB_SOURCE"])
    candidates = [folder / "shared" / "third_party" / "DCPLib" for folder in ROOT.parents]
    return next((c for c in candidates if (c / "CMakeLists.txt").is_file()), candidates[0])


def programs() -> dict[str, Path]:
    """Program name -> built executable, building what the cache does not hold yet (DcplibUnavailable if not)."""
    source = dcplib_source()
    if not (source / "CMakeLists.txt").is_file():
        raise DcplibUnavailable(f"no DCPLib source at {source} (set DCPLIB_SOURCE)")
    compiler = shutil.which(os.environ.get("CXX", "g++")) or shutil.which("c++")
    missing = [tool for tool, found in (("cmake", shutil.which("cmake")), ("a C++ compiler", compiler)) if not found]
    if missing:
        raise DcplibUnavailable(f"{' and '.join(missing)} not found (DCPLib's build needs both)")
    cache = _cache_root() / _key(source, compiler)
    cache.mkdir(parents=True, exist_ok=True)
    with open(cache / ".lock", "w") as lock:  # test workers building at once: one builds, the others wait
        fcntl.flock(lock, fcntl.LOCK_EX)
        prefix = cache / "prefix"
        if not (prefix / "include" / "DCPLib" / "core").is_dir():
            _install_dcplib(source, prefix)
        with ThreadPoolExecutor(max_workers=2) as pool:  # the compiler is the slow part: one per core
            built = {name: pool.submit(_compiled, name, source, prefix, cache, compiler) for name in PROGRAMS}
            return {name: future.result() for name, future in built.items()}


def free_udp_port() -> int:
    """A loopback UDP port free now (for a program that binds it itself)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def contact_slave(built: dict, folder: Path, op_mode: str = "NRT"):
    """The contact slave (``built``: programs()) in its own process on a free loopback port: the process and the
    description it wrote into ``folder`` (DCPLib's writer)."""
    description = Path(folder) / f"dcplib_contact_slave_{op_mode}.xml"
    process = subprocess.Popen([built["contact_slave"], str(free_udp_port()), str(description), op_mode],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        if process.stdout.readline().strip() != "ready":
            raise DcplibUnavailable(f"the DCPLib contact slave did not start: {process.stderr.read().strip()}")
        yield process, description
    finally:
        process.kill()
        process.communicate(timeout=10)


def _cache_root() -> Path:
    return Path(os.environ.get("DCPLIB_CACHE", Path.home() / ".cache" / "rover-cosim" / "dcplib"))


def _key(source: Path, compiler: str) -> str:
    """A hash of DCPLib's files, the programs' own sources and the compiler's version."""
    digest = hashlib.sha256()
    files = sorted(p for p in source.rglob("*") if p.is_file() and ".git" not in p.parts)
    files += sorted(p for p in OWN_SOURCES.iterdir() if p.is_file()) + sorted(PENALTY_LAW.glob("*.h"))
    for path in files:
        digest.update(str(path.name).encode() + b"\0" + path.read_bytes())
    digest.update(subprocess.run([compiler, "--version"], capture_output=True).stdout)
    digest.update(" ".join(COMPILER_FLAGS).encode())
    return digest.hexdigest()[:16]


def _install_dcplib(source: Path, prefix: Path) -> None:
    with tempfile.TemporaryDirectory(prefix="dcplib-build-") as build:
        _run(["cmake", "-S", str(source), "-B", build, f"-DCMAKE_INSTALL_PREFIX={prefix}"], "configuring DCPLib")
        _run(["cmake", "--build", build, "--target", "install", "-j2"], "installing DCPLib")


def _compiled(name: str, source: Path, prefix: Path, cache: Path, compiler: str) -> Path:
    target = cache / name
    if target.is_file():
        return target
    sources, includes, libraries = PROGRAMS[name]
    headers = prefix / "include" / "DCPLib"
    command = [compiler, *COMPILER_FLAGS, *(f"-I{headers / part}" for part in ("core", "ethernet", "master",
                                                                               "slave", "xml", "zip")),
               *(f"-I{source / folder}" for folder in includes if not Path(folder).is_absolute()),
               *(f"-I{folder}" for folder in includes if Path(folder).is_absolute()),
               "-o", str(target) + ".partial", *(str(source / s) for s in sources), *libraries]
    _run(command, f"compiling {name}")
    os.replace(str(target) + ".partial", target)
    return target


def _run(command: list[str], what: str) -> None:
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines()
        first_error = next((line for line in lines if "error" in line.lower()), lines[-1] if lines else "")
        raise DcplibUnavailable(f"{what} failed ({first_error.strip()}); DCPLib needs cmake, a C++17 compiler and "
                                f"the Debian packages {' '.join(DEBIAN_PACKAGES)}")


if __name__ == "__main__":
    try:
        built = programs()
    except DcplibUnavailable as exc:
        print(f"DCPLib programs not built: {exc}", file=sys.stderr)
        sys.exit(1)
    print(f"DCPLib programs built in {next(iter(built.values())).parent}")
