"""The product names no tracker entries: a reader of README.md, docs/ or the sources
has no tracker, so "issue 11" or "(#12)" says nothing; say what is meant instead."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: What the product is made of (tests/ may name the defects their cases come from).
PRODUCT = ["README.md", "docs", "fmu_src", "benchmarks", "examples", "scenarios", "studies"]

SUFFIXES = {".md", ".py", ".c", ".h", ".toml", ".sh", ".txt", ".json", ".xml", ".html"}

#: "issue 11", "issues 9 and 12", "Issue #3", "#12" (not "#include", "#define", a
#: colour "#1f77b4" or "&#10;"), and "BRIEF" (a task sheet's word).
TRACKER = re.compile(r"\bissues? #?\d+|(?<![\w&#])#\d+\b(?![0-9a-fA-F])|\bBRIEF\b", re.IGNORECASE)


def product_files():
    for name in PRODUCT:
        top = ROOT / name
        paths = [top] if top.is_file() else sorted(top.rglob("*")) if top.is_dir() else []
        for path in paths:
            if path.is_file() and path.suffix in SUFFIXES and "__pycache__" not in path.parts:
                yield path


def test_no_tracker_number_in_the_product():
    found = [f"{path.relative_to(ROOT)}:{number}: {line.strip()[:100]}"
             for path in product_files()
             for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
             if TRACKER.search(line)]
    assert found == [], "tracker references in the product (say what is meant):\n" + "\n".join(found)


@pytest.mark.parametrize("text, found", [
    ("force-driven scenarios (issue 11)", True), ("Issues 9 and 12", True), ("see #12", True),
    ("BRIEF item 4", True), ("#include <math.h>", False), ('color="#1f77b4"', False),
    ("an issue with 3 wheels", False), ("&#10;", False), ("index #0 of", True),
])
def test_the_pattern(text, found):
    assert bool(TRACKER.search(text)) == found
