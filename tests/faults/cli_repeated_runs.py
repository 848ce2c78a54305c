"""Run a system file N times in one process; print, after each run, the number of memory
mappings of libraries from unzipped FMUs and of deleted files.

Usage: python cli_repeated_runs.py SYSTEM.toml MODELS_DIR N
"""
import sys

from cobotfmi.cosim import run_system


def mappings():
    lines = open("/proc/self/maps").read().splitlines()
    unzipped = sum(1 for line in lines if ".so" in line and "cobotfmi_engine_" in line)
    deleted = sum(1 for line in lines if "(deleted)" in line and "cobotfmi_engine_" in line)
    return unzipped, deleted


system, models, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
for _ in range(count):
    run_system(system, quiet=True, models_dir=models)
    print(*mappings(), flush=True)
