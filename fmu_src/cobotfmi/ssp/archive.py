"""SSP 1.0 archive basics: XML namespaces, member names, the default experiment, the error type."""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

__all__ = ["OSP_ANNOTATION", "SSD_NAME", "SSP_NAMESPACES", "SspError", "SspExperiment", "ssp_experiment"]

#: XML namespaces of SSP 1.0 (and the OSP annotation read by libcosim).
SSP_NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in SSP_NAMESPACES.items():
    ET.register_namespace(_prefix, _uri)

SSD_NAME = "SystemStructure.ssd"
OSP_ANNOTATION = "com.opensimulationplatform"
SCHEMES = ("gauss-seidel", "jacobi")

_SSD, _SSC, _SSV, _OSP = (f"{{{SSP_NAMESPACES[k]}}}" for k in ("ssd", "ssc", "ssv", "osp"))

class SspError(ValueError):
    """An SSP file that cannot be written, read or run; the message says what is wrong."""




@dataclasses.dataclass(frozen=True)
class SspExperiment:
    """The default experiment of an SSP: start and stop time, communication step (s)."""

    start_time: float
    stop_time: float | None
    step_size: float | None


def check_archive(path) -> None:
    """Raise :class:`SspError` unless `path` is an existing zip file (as an SSP must be)."""
    path = Path(path)
    if not path.exists():
        raise SspError(f"no SSP file {path}")
    if path.is_dir():
        raise SspError(f"{path} is a directory, not an SSP archive (a .ssp zip file)")
    if not zipfile.is_zipfile(path):
        raise SspError(f"{path} is not an SSP archive: not a zip file")


def ssp_experiment(path) -> SspExperiment:
    """Read ``ssd:DefaultExperiment`` (and the OSP step size annotation) of an SSP archive."""
    check_archive(path)
    try:
        with zipfile.ZipFile(path) as archive:
            root = ET.fromstring(archive.read(SSD_NAME))
    except KeyError:
        raise SspError(f"{path} is not an SSP archive: it has no {SSD_NAME}") from None
    except (zipfile.BadZipFile, ET.ParseError) as error:
        raise SspError(f"{path} is not a readable SSP archive: {error}") from error
    experiment = root.find(_SSD + "DefaultExperiment")
    if experiment is None:
        return SspExperiment(0.0, None, None)
    step = None
    for algorithm in experiment.iterfind(f"{_SSD}Annotations/{_SSC}Annotation/{_OSP}Algorithm/"
                                         f"{_OSP}FixedStepAlgorithm"):
        step = float(algorithm.get("baseStepSize"))
    stop = experiment.get("stopTime")
    return SspExperiment(float(experiment.get("startTime", 0.0)), None if stop is None else float(stop), step)

