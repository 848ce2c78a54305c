"""The native FMUs' binaries for other platforms: cross-compiled with ``zig cc``.

``zig cc`` (the PyPI package ``ziglang``, ``pip install 'cobotfmi[cross]'``) is a clang
that carries the C libraries of every target it supports, so one Linux machine builds

=================  ===========================  =========================================
FMI 2.0 folder     zig target(s)                the binary needs
=================  ===========================  =========================================
``linux64``        ``x86_64-linux-gnu.2.17``    glibc >= 2.17 (libc.so.6, libm.so.6 only)
``win64``          ``x86_64-windows-gnu``       Windows 10 or later (the Universal C runtime)
``darwin64``       ``x86_64-macos.11.0`` and    macOS >= 11; one universal (fat) dylib of
                   ``aarch64-macos.11.0``       both, so x86_64 and Apple-silicon hosts load it
``aarch64-linux``  ``aarch64-linux-gnu.2.17``   glibc >= 2.17 on 64-bit ARM
=================  ===========================  =========================================

FMI 2.0 names only ``linux64``, ``win64`` and ``darwin64`` ("64" meaning x86_64); for
other platforms FMI 2.0.5 refers to FMI 3.0's platform tuples, hence ``aarch64-linux``.
Tools on Apple silicon read FMI 2.0 binaries from ``darwin64`` (fmpy, the FMI Library,
FMI.jl), where the Modelica Reference-FMUs ship an x86_64-only dylib for FMI 2.0
(``aarch64-darwin`` only in their FMI 3.0 FMUs): the universal dylib here loads in both
kinds of process. zig cannot link two architectures into one file, so
:func:`universal_dylib` joins the two thin dylibs as ``lipo -create`` does (a fat header
and the slices, page aligned); each slice keeps the ad-hoc code signature zig's linker
gives arm64 code, which macOS requires.

The flags are the host build's (``-std=c99 -O3 -fno-math-errno -fvisibility=hidden``)
plus ``-ffp-contract=off``: gcc under ``-std=c99`` fuses no multiply-add, clang would
wherever the target has FMA (every aarch64), so this keeps the arithmetic of every
binary the same IEEE operations. zig keeps what it built (each target's C library,
minutes the first time; the compiled files) in ``ZIG_GLOBAL_CACHE_DIR``, by default
``$XDG_CACHE_HOME/cobotfmi/zig`` (``~/.cache/cobotfmi/zig``), so later builds take
seconds.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import struct
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path


class CrossBuildError(RuntimeError):
    """A cross-compilation failed or cannot run (no zig, an unknown platform)."""


@dataclass(frozen=True)
class Platform:
    """One ``binaries/<folder>/`` of an FMI 2.0 FMU and how to build its library."""

    folder: str
    zig_targets: tuple
    extension: str
    needs: str

    def library_name(self, identifier):
        return f"{identifier}{self.extension}"


#: Every platform ``--platforms all`` builds, in the order they are built.
PLATFORMS = {
    "linux64": Platform("linux64", ("x86_64-linux-gnu.2.17",), ".so",
                        "x86_64 Linux with glibc >= 2.17 (RHEL/CentOS 7, Ubuntu 14.04, Debian 8 "
                        "and later); libc.so.6 and libm.so.6 only"),
    "win64": Platform("win64", ("x86_64-windows-gnu",), ".dll",
                      "x86_64 Windows 10 or later (earlier with the Universal C runtime "
                      "update); KERNEL32.dll and the UCRT (api-ms-win-crt-*.dll) only"),
    "darwin64": Platform("darwin64", ("x86_64-macos.11.0", "aarch64-macos.11.0"), ".dylib",
                         "macOS 11 or later, Intel or Apple silicon (universal x86_64 + arm64 "
                         "dylib); libSystem only"),
    "aarch64-linux": Platform("aarch64-linux", ("aarch64-linux-gnu.2.17",), ".so",
                              "64-bit ARM Linux with glibc >= 2.17; libc.so.6 and libm.so.6 only"),
}
#: The ``--platforms`` words besides the folder names.
HOST, ALL = "host", "all"
#: The host build's flags without -fPIC and -shared, plus no FMA contraction (see above).
ZIG_CFLAGS = ("-std=c99", "-O3", "-fno-math-errno", "-ffp-contract=off", "-fvisibility=hidden")
INSTALL_HINT = "pip install 'cobotfmi[cross]' (the PyPI package ziglang)"


def host_platform():
    """The FMI 2.0 folder of the machine's own binaries: what ``--platforms host`` builds."""
    import platform as _platform
    machine = _platform.machine().lower()
    if sys.platform.startswith("linux"):
        return "aarch64-linux" if machine in ("aarch64", "arm64") else "linux64"
    if sys.platform == "darwin":
        return "darwin64"
    if sys.platform.startswith("win"):
        return "win64"
    raise CrossBuildError(f"no FMI 2.0 platform folder for this machine ({sys.platform}, {machine})")


def parse_platforms(text):
    """``host``, ``all`` or a comma-separated LIST -> [(folder, cross)] in build order.

    ``cross`` is False for the host build (the system C compiler), True for zig. ``host``
    may appear in a LIST (``host,win64``); a folder named twice is an error.

    Raises
    ------
    CrossBuildError
        For a word that is none of these, naming the ones allowed.
    """
    words = [w.strip() for w in str(text).split(",") if w.strip()]
    if words == [ALL]:
        return [(name, True) for name in PLATFORMS]
    chosen = []
    for word in words or [HOST]:
        if word == HOST:
            entry = (host_platform(), False)
        elif word in PLATFORMS:
            entry = (word, True)
        else:
            raise CrossBuildError(f"unknown platform {word!r} in --platforms {text!r}; expected "
                                  f"'{HOST}', '{ALL}' or a comma-separated list of "
                                  f"{', '.join(PLATFORMS)}")
        if entry[0] in [folder for folder, _ in chosen]:
            host_too = HOST in words and entry[0] == host_platform()
            raise CrossBuildError(f"--platforms {text!r} names {entry[0]} twice"
                                  + (f" ('{HOST}' is {entry[0]} on this machine)" if host_too else ""))
        chosen.append(entry)
    return chosen


def zig_cache_directory():
    """Where zig keeps its caches between builds (``ZIG_GLOBAL_CACHE_DIR`` if set)."""
    if os.environ.get("ZIG_GLOBAL_CACHE_DIR"):
        return Path(os.environ["ZIG_GLOBAL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cobotfmi" / "zig"


def zig_command():
    """``[python, -m, ziglang]``.

    Raises
    ------
    CrossBuildError
        One line naming the extra to install, if ``ziglang`` is not installed.
    """
    import importlib.util
    if importlib.util.find_spec("ziglang") is None:
        raise CrossBuildError(f"cross-compiling needs zig: {INSTALL_HINT}, or build with "
                              "--platforms host")
    return [sys.executable, "-m", "ziglang"]


def _zig_environment():
    environment = dict(os.environ)
    cache = zig_cache_directory()
    cache.mkdir(parents=True, exist_ok=True)
    environment["ZIG_GLOBAL_CACHE_DIR"] = str(cache)
    environment.setdefault("ZIG_LOCAL_CACHE_DIR", str(cache))
    return environment


def zig_cc(target, arguments, timeout=1800):
    """Run ``zig cc -target TARGET ARGUMENTS``; the CompletedProcess (output captured).

    The timeout covers zig's first build of the target's C library (minutes).
    """
    command = [*zig_command(), "cc", "-target", target, *arguments]
    try:
        return subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                              env=_zig_environment())
    except OSError as error:
        raise CrossBuildError(f"cannot run zig ({' '.join(command[:3])}): {error}") from None


def stable_sources(sources_dir, source_files):
    """A copy of the sources in the zig cache, in a directory named by their digest.

    zig keys its cache of compiled files on their paths as well as their contents: compiled
    from the same path, an unchanged FMU's files come from the cache (0.2 s instead of 5 s
    per target and FMU, measured), where a fresh temporary directory would miss it.
    """
    sources_dir = Path(sources_dir)
    digest = hashlib.sha256()
    names = sorted(p.name for p in sources_dir.iterdir() if p.is_file())
    for name in names:
        digest.update(name.encode() + b"\0" + (sources_dir / name).read_bytes() + b"\0")
    stable = zig_cache_directory() / "cobotfmi-sources" / digest.hexdigest()[:32]
    if not (stable / ".complete").is_file():
        stable.mkdir(parents=True, exist_ok=True)
        for name in names:
            shutil.copyfile(sources_dir / name, stable / name)
        (stable / ".complete").write_text("")
    return stable


def compile_for(platform, sources_dir, source_files, output):
    """Compile the sources into ``output``, the library of one :data:`PLATFORMS` entry
    (the zig targets of a universal dylib in parallel).

    Raises
    ------
    CrossBuildError
        With zig's messages, if a compilation fails.
    """
    platform = PLATFORMS[platform] if isinstance(platform, str) else platform
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    sources_dir = stable_sources(sources_dir, source_files)
    sources = [str(sources_dir / name) for name in source_files]
    with tempfile.TemporaryDirectory(prefix="cobotfmi-zig-") as tmp:
        def one(target):
            # zig writes an import library (and more) next to a DLL: keep only the library
            library = Path(tmp) / target / output.name
            library.parent.mkdir()
            flags = [*ZIG_CFLAGS, "-shared", "-s"]   # -s: no debug info (the exports stay)
            if "windows" not in target:
                flags.append("-fPIC")
            if "macos" in target:
                flags += [f"-Wl,-install_name,@rpath/{output.name}"]
            process = zig_cc(target, [*flags, f"-I{sources_dir}", "-o", str(library), *sources,
                                      "-lm"])
            if process.returncode != 0:
                raise CrossBuildError(f"zig cc -target {target} failed for {output.name}:\n"
                                      f"{process.stderr[-4000:]}")
            return library
        with ThreadPoolExecutor(max_workers=len(platform.zig_targets)) as pool:
            slices = list(pool.map(one, platform.zig_targets))
        if len(slices) == 1:
            shutil.copyfile(slices[0], output)
        else:
            universal_dylib(slices, output)
    return output


def compile_platforms(platforms, sources_dir, source_files, outputs):
    """:func:`compile_for` of several platforms at once (zig runs one process per target;
    the machine's cores take them in parallel)."""
    with ThreadPoolExecutor(max_workers=max(1, min(len(platforms), os.cpu_count() or 1))) as pool:
        return list(pool.map(lambda pair: compile_for(pair[0], sources_dir, source_files, pair[1]),
                             zip(platforms, outputs)))


#: Mach-O magic numbers (mach-o/loader.h, mach-o/fat.h).
_MH_MAGIC_64 = 0xFEEDFACF
_FAT_MAGIC = 0xCAFEBABE
#: log2 of the slice alignment lipo uses for arm64 (16 KiB pages) and x86_64 (4 KiB).
_SLICE_ALIGN = {0x0100000C: 14, 0x01000007: 12}


def universal_dylib(thin_libraries, output):
    """Join thin 64-bit Mach-O files into one universal (fat) file, as ``lipo -create``.

    The fat header is big-endian: magic, count, then per slice (cputype, cpusubtype,
    offset, size, log2 alignment); each slice starts at a multiple of its alignment.
    """
    slices = [Path(p).read_bytes() for p in thin_libraries]
    entries, offset = [], 4096   # lipo starts the first slice on a page too
    for data in slices:
        magic, cputype, cpusubtype = struct.unpack_from("<IiI", data)
        if magic != _MH_MAGIC_64:
            raise CrossBuildError(f"not a thin 64-bit Mach-O file: {thin_libraries}")
        align = _SLICE_ALIGN.get(cputype, 14)
        offset = -(-offset // (1 << align)) * (1 << align)
        entries.append((cputype, cpusubtype, offset, len(data), align))
        offset += len(data)
    with open(output, "wb") as handle:
        handle.write(struct.pack(">II", _FAT_MAGIC, len(entries)))
        for entry in entries:
            handle.write(struct.pack(">iIIII", *entry))
        for (_, _, start, _, _), data in zip(entries, slices):
            handle.write(b"\0" * (start - handle.tell()))
            handle.write(data)
    return Path(output)
