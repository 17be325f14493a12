"""Build the project's FMUs from their sources in fmus/ with the system C compiler.

Each FMU source folder holds ``modelDescription.xml`` and ``sources/<modelIdentifier>.c`` (which
includes the shared FMI frame from fmus/common). The build compiles that one file with ``cc`` against
the FMI headers fmpy ships, and zips modelDescription.xml, the shared library under
binaries/<platform>/ and the sources into ``<out>/<modelIdentifier>.fmu``. Built FMUs are never
committed; tests and users build them (``cosim build-fmus``).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

from fmpy import platform, platform_tuple, sharedLibraryExtension
from fmpy.model_description import read_model_description

FMU_SOURCES = Path(__file__).resolve().parents[1] / "fmus"


class FmuBuildError(RuntimeError):
    """The C compiler is missing or failed."""


def fmi_headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def source_folders(root: Path = FMU_SOURCES) -> list[Path]:
    return sorted(p.parent for p in root.glob("*/modelDescription.xml"))


def build_fmu(source: Path, out_dir: Path, compiler: str | None = None) -> Path:
    """Compile and package one FMU; returns the .fmu path (rebuilt only when a source is newer)."""
    source, out_dir = Path(source), Path(out_dir)
    description = read_model_description(str(source / "modelDescription.xml"), validate=False)
    identifier = description.coSimulation.modelIdentifier
    target = out_dir / f"{identifier}.fmu"
    inputs = [source / "modelDescription.xml", *sorted((source / "sources").glob("*")),
              *sorted((source.parent / "common").glob("*"))]
    if target.exists() and target.stat().st_mtime >= max(p.stat().st_mtime for p in inputs):
        return target
    compiler = compiler or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not compiler:
        raise FmuBuildError("no C compiler found (cc/gcc, or set CC): needed to build the FMUs in fmus/")
    binary_dir = platform if description.fmiVersion.startswith("2") else platform_tuple
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        library = Path(tmp) / f"{identifier}{sharedLibraryExtension}"
        command = [compiler, "-shared", "-fPIC", "-O2", "-std=c99", f"-I{fmi_headers()}",
                   str(source / "sources" / f"{identifier}.c"), "-o", str(library), "-lm"]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            raise FmuBuildError(f"building {identifier}: {' '.join(command)} failed:\n{result.stderr}")
        partial = target.with_suffix(".fmu.part")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as fmu:
            fmu.write(source / "modelDescription.xml", "modelDescription.xml")
            fmu.write(library, f"binaries/{binary_dir}/{library.name}")
            for path in inputs[1:]:
                fmu.write(path, f"sources/{path.relative_to(source.parent)}")
        partial.replace(target)
    return target


def build_all(out_dir: Path, root: Path = FMU_SOURCES) -> list[Path]:
    return [build_fmu(folder, out_dir) for folder in source_folders(root)]
