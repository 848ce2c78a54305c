"""Builds shared by every worker of one test run (pytest-xdist), made once.

The suite runs on every core (``-n auto`` in pyproject.toml). A session fixture runs
once per worker, so a build it makes (the FMUs, the native libraries) would be made
once per worker. :func:`shared_directory` makes it once per run instead: the first
worker to ask builds into a directory common to the run's workers under a file lock,
and the others wait for it and reuse it. The directory's name carries a digest of
everything the build reads (the package's sources, the test's own sources, the
Python version), so a build made from other sources is never reused.
"""

import hashlib
import os
import shutil
import sys
from pathlib import Path

from filelock import FileLock

ROOT = Path(__file__).resolve().parents[1]

#: What every build of the tests reads: the package and the example cobots.
SOURCES = (ROOT / "fmu_src" / "cobotfmi", ROOT / "examples")

_DIGESTS = {}


def sources_digest(*extra):
    """SHA-256 (16 hex digits) of the files under :data:`SOURCES` and ``extra`` (files or
    directories), their relative paths, and the Python version."""
    key = tuple(str(p) for p in extra)
    if key not in _DIGESTS:
        digest = hashlib.sha256(sys.version.encode())
        for top in (*SOURCES, *map(Path, extra)):
            files = [top] if top.is_file() else sorted(p for p in top.rglob("*") if p.is_file()
                                                         and "__pycache__" not in p.parts)
            for path in files:
                digest.update(str(path.relative_to(ROOT)).encode() + b"\0")
                digest.update(path.read_bytes() + b"\0")
        _DIGESTS[key] = digest.hexdigest()[:16]
    return _DIGESTS[key]


def run_directory(tmp_path_factory):
    """The temporary directory common to this run's workers (the session's own without
    xdist: a directory shared between runs would keep builds across runs)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def shared_directory(tmp_path_factory, name, build, extra_sources=()):
    """A directory ``name-<digest>`` filled once per run by ``build(directory)``.

    Waits for another worker's build of the same directory; a build that failed (an
    exception) leaves nothing behind, so the next worker to ask tries again and
    reports its own error.
    """
    directory = run_directory(tmp_path_factory) / f"{name}-{sources_digest(*extra_sources)}"
    done = directory.with_name(directory.name + ".built")  # not inside: tests list the directory
    with FileLock(str(directory) + ".lock"):
        if not done.exists():
            shutil.rmtree(directory, ignore_errors=True)  # what a failed or killed build left
            directory.mkdir(parents=True)
            try:
                build(directory)
            except BaseException:
                shutil.rmtree(directory, ignore_errors=True)
                raise
            done.touch()
    return directory
