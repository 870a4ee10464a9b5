"""Build icl-gym's own plants from their source FMUs (C + modelDescription.xml) with fmpy, once per machine.

A plant is a folder under ``icl_gym/fmu/plants/`` (``modelDescription.xml``, ``model.c``, for FMI 3.0 also
``buildDescription.xml``) plus the shared FMI wrappers in ``plants/csrc/``. :func:`built_fmu` assembles the
source FMU, compiles it with fmpy's CMake project (the C compiler and CMake of the machine; the ``cmake`` wheel
comes with fmpy), and caches the resulting binary FMU under ``$ICL_GYM_CACHE/fmu`` (default
``~/.cache/icl_gym/fmu``) keyed by a hash of the sources, the platform and fmpy's version: a changed source
rebuilds, an unchanged one costs nothing. Writes are atomic (a build in a temporary folder, then a rename).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

PLANTS_DIR = Path(__file__).resolve().parent / "plants"
SHARED_SOURCES = PLANTS_DIR / "csrc"


class FmuBuildError(RuntimeError):
    """A bundled plant could not be built: the message names the plant and the tool's last lines."""


def bundled_plants() -> list[str]:
    return sorted(p.name for p in PLANTS_DIR.iterdir() if (p / "modelDescription.xml").is_file())


def _plant_dir(name: str) -> Path:
    if name not in bundled_plants():
        raise FmuBuildError(f"unknown bundled plant {name!r}; bundled: {bundled_plants()}")
    return PLANTS_DIR / name


def _fmi3(plant: Path) -> bool:
    return (plant / "buildDescription.xml").is_file()


def _source_files(plant: Path) -> list[Path]:
    wrapper = ("fmi3_cs.c", "fmi3_stubs.c") if _fmi3(plant) else ("fmi2_cs.c", "fmi2_stubs.c")
    shared = [SHARED_SOURCES / n for n in ("plant.h", "plant_core.c", *wrapper)]
    return [plant / "model.c", *shared]


def cache_dir() -> Path:
    root = os.environ.get("ICL_GYM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "icl_gym"
    )
    return Path(root) / "fmu"


def source_hash(name: str) -> str:
    import fmpy

    plant = _plant_dir(name)
    h = hashlib.sha256(f"{fmpy.__version__}|{fmpy.platform_tuple}|{sys.platform}".encode())
    for p in [plant / "modelDescription.xml", *_source_files(plant)] + (
        [plant / "buildDescription.xml"] if _fmi3(plant) else []
    ):
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def write_source_fmu(name: str, out: str | Path) -> Path:
    """The plant as a source FMU (no binaries): what another tool (or fmpy's ``compile``) would build."""
    plant, out = _plant_dir(name), Path(out)
    with tempfile.TemporaryDirectory() as tmp:
        _assemble(plant, Path(tmp))
        _zip(Path(tmp), out)
    return out


def _assemble(plant: Path, root: Path) -> None:
    (root / "sources").mkdir(parents=True)
    shutil.copy(plant / "modelDescription.xml", root / "modelDescription.xml")
    if _fmi3(plant):
        shutil.copy(plant / "buildDescription.xml", root / "sources" / "buildDescription.xml")
    for src in _source_files(plant):
        shutil.copy(src, root / "sources" / src.name)


def _zip(folder: Path, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(folder).as_posix())
    os.replace(tmp, out)


def _cmake() -> str:
    local = Path(sys.executable).parent / "cmake"
    found = str(local) if local.is_file() else shutil.which("cmake")
    if not found:
        raise FmuBuildError("building an FMU needs CMake: pip install cmake (fmpy depends on it)")
    return found


def build(name: str, out: str | Path) -> Path:
    """Compile the bundled plant ``name`` into a binary FMU at ``out`` (a source + binary FMU)."""
    import fmpy
    from fmpy.build import create_cmake_settings

    plant, out = _plant_dir(name), Path(out)
    cmake = _cmake()
    with tempfile.TemporaryDirectory(prefix=f"icl_fmu_build_{name}_") as tmp:
        root, build_dir = Path(tmp) / "fmu", Path(tmp) / "build"
        build_dir.mkdir()
        _assemble(plant, root)
        create_cmake_settings(root, build_dir)
        source_dir = Path(fmpy.__file__).parent / "c-code"
        for cmd in (
            [cmake, "-S", str(source_dir), "-B", str(build_dir)],
            [cmake, "--build", str(build_dir), "--target", "install", "--config", "Release"],
        ):
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-12:])
                hint = " (is a C compiler installed? CMake found none)" if "CMAKE_C_COMPILER" in tail else ""
                raise FmuBuildError(f"building plant {name!r} failed{hint}: {' '.join(cmd[:2])} ...\n{tail}")
        _zip(root, out)
    return out


def cannot_build() -> str | None:
    """Why this machine cannot build a source FMU (no CMake, no C compiler), or None when it can."""
    try:
        _cmake()
    except FmuBuildError as exc:
        return str(exc)
    if not (os.environ.get("CC") or any(shutil.which(c) for c in ("cc", "gcc", "clang"))):
        return "building an FMU needs a C compiler (cc, gcc or clang on PATH, or $CC)"
    return None


def built_fmu(name: str) -> Path:
    """The cached binary FMU of the bundled plant ``name`` (built on first use, about a second)."""
    target = cache_dir() / f"{name}-{source_hash(name)}.fmu"
    if not target.is_file():
        build(name, target)
    return target
