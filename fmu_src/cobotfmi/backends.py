"""The two FMU backends, pythonfmu (``cobotfmi.fmi``) and native C (``cobotfmi.native``):
which one a models directory holds, and building what a run needs in that backend."""

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .fmi import build as pythonfmu_build
from .native import ensure_native_fmus
from .native.model_description import GENERATION_TOOL as NATIVE_GENERATION_TOOL

BACKENDS = ("pythonfmu", "native")


def fmu_backend(fmu):
    """'native' or 'pythonfmu' for an FMU file, from its modelDescription's generationTool;
    None if it is not a readable FMU."""
    try:
        with zipfile.ZipFile(fmu) as archive:
            tool = ET.fromstring(archive.read("modelDescription.xml")).get("generationTool", "")
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None
    return "native" if tool == NATIVE_GENERATION_TOOL else "pythonfmu"


def directory_backends(models_dir):
    """The set of backends of the FMUs in ``models_dir`` (empty for none)."""
    return {fmu_backend(fmu) for fmu in Path(models_dir).glob("*.fmu")} - {None}


def ensure_fmus(architectures, models_dir, backend=None, progress=None):
    """Build the Operator's and the architectures' FMUs into ``models_dir`` where missing or
    stale, in ``backend`` (default: the one the directory holds, else pythonfmu), never
    replacing FMUs of the other backend.

    Raises
    ------
    ValueError
        If the directory holds FMUs of the other backend (or of both).
    """
    held = directory_backends(models_dir)
    if backend is None:
        backend = held.pop() if len(held) == 1 else "pythonfmu"
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    other = {"pythonfmu": "native", "native": "pythonfmu"}[backend]
    if other in held:
        hint = "--backend native" if other == "native" else "the default --backend pythonfmu"
        raise ValueError(f"{models_dir} holds {other} FMUs, which a {backend} build would "
                         f"replace; run with {hint}, or give --models another directory")
    unique = list({a.name: a for a in architectures}.values())
    if backend == "native":
        return ensure_native_fmus(unique, models_dir, progress=progress)
    return pythonfmu_build.ensure_fmus(unique, models_dir, progress=progress)
