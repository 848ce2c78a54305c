"""The twin table of docs/native-runtime.md ("Python and C, function for function")
matches the code: every Python function it names exists in core/ (read with ``ast``),
every C function it names is defined in native/runtime/ (a regular expression over the
function definitions), and every public function or method of a per-step module of
core/ is in the table or in its list of functions without a C twin."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "fmu_src" / "cobotfmi" / "core"
RUNTIME = ROOT / "fmu_src" / "cobotfmi" / "native" / "runtime"
DOC = ROOT / "docs" / "native-runtime.md"
SECTION = "## Python and C, function for function"

#: core/ modules whose functions need not be in the tables (see the section's text).
SET_UP_MODULES = {"__init__", "errors", "parameters"}

_C_DEFINITION = re.compile(r"^(?!static\b)(?:[A-Za-z_]\w*[\s*]+)+?\**(cobot_\w+)\s*\([^;{]*\)\s*\{",
                           re.M | re.S)


def python_functions(path):
    """Public module-level functions and methods of public classes of one module, as
    ``module.function`` and ``module.Class.method``."""
    module = path.stem
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
            names.add(f"{module}.{node.name}")
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            names.update(f"{module}.{node.name}.{item.name}" for item in node.body
                         if isinstance(item, ast.FunctionDef) and not item.name.startswith("_"))
    return names


def c_functions(text):
    """The names of the non-static functions defined (not declared) in C source ``text``."""
    return set(_C_DEFINITION.findall(re.sub(r"/\*.*?\*/|//[^\n]*", " ", text, flags=re.S)))


def tables():
    """(twins: list of (python names, C names), no_twin: {python name: reason}) from the
    section's two tables."""
    text = DOC.read_text()
    assert SECTION in text, f"{DOC} lost its section {SECTION!r}"
    section = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    rows = [[cell.strip() for cell in line.strip().strip("|").split("|")]
            for line in section.splitlines() if line.startswith("| `")]
    twins, no_twin = [], {}
    for left, right in rows:
        python = re.findall(r"`([\w.]+)`", left)
        c = re.findall(r"`(cobot_\w+)`", right)
        if c and right.startswith("`cobot_"):
            twins.append((python, c))
        else:
            no_twin.update((name, right) for name in python)
    return twins, no_twin


PYTHON = set().union(*(python_functions(p) for p in sorted(CORE.glob("*.py"))))
PER_STEP = set().union(*(python_functions(p) for p in sorted(CORE.glob("*.py"))
                         if p.stem not in SET_UP_MODULES))
C = set().union(*(c_functions(p.read_text()) for p in sorted(RUNTIME.glob("*.c"))))
TWINS, NO_TWIN = tables()


def test_the_parsers_see_both_sides():
    assert len(TWINS) > 50 and len(NO_TWIN) > 30
    assert "loop.finish_steering_rates" in PYTHON and "cobot_finish_steering_rates" in C
    assert "cobot_agreement_errors" in C  # a definition; its declaration in the .h is not read


def test_every_python_function_in_the_table_exists():
    named = [name for python, _ in TWINS for name in python] + list(NO_TWIN)
    assert sorted(set(named) - PYTHON) == []


def test_every_c_function_in_the_table_is_defined():
    assert sorted({name for _, c in TWINS for name in c} - C) == []


def test_every_per_step_python_function_has_a_twin_or_a_reason():
    paired = {name for python, _ in TWINS for name in python}
    missing = sorted(PER_STEP - paired - set(NO_TWIN))
    assert missing == [], (f"public functions of core/ in neither table of {DOC.name} "
                           f"({SECTION!r}): write their C twin or say why there is none: {missing}")


def test_no_function_is_both_paired_and_unpaired():
    assert sorted({name for python, _ in TWINS for name in python} & set(NO_TWIN)) == []


def test_each_python_function_has_one_c_implementation():
    """A Python function has one C twin: no formula is written twice in C (as
    finish_steering_rates was, in cobot_controller.c and cobot_walls.c)."""
    definitions = {}
    for path in sorted(RUNTIME.glob("*.c")):
        for name in c_functions(path.read_text()):
            definitions.setdefault(name, []).append(path.name)
    assert {name: files for name, files in definitions.items() if len(files) > 1} == {}
    # the path-following steering law ends with the same code as free and walls mode,
    # not with a copy of it (its agreement term and steering-rate clip were copied into
    # cobot_steering_evaluate). The law is cobot_steering_evaluate_integral (with the
    # integral loop's state z); cobot_steering_evaluate is that law with z = NULL and
    # must delegate to it, or end with finish_rates itself.
    text = (RUNTIME / "cobot_controller.c").read_text()

    def body_of(name):
        body = text[text.index(f"int {name}("):]
        return body[:body.index("\n}\n")]

    law, plain = body_of("cobot_steering_evaluate_integral"), body_of("cobot_steering_evaluate")
    assert "finish_rates(" in law
    assert "finish_rates(" in plain or "cobot_steering_evaluate_integral(" in plain
    for body in (law, plain):
        assert "limit ?" not in body and "agreement_errors_at(" not in body


@pytest.mark.parametrize("source, expected", [
    ("int cobot_a(const double *x,\n            int n)\n{\n    return 0;\n}\n", {"cobot_a"}),
    ("static int cobot_b(void)\n{\n    return 0;\n}\n", set()),
    ("int cobot_c(int n);\n", set()),
    ("const CobotPath *cobot_d(int n)\n{\n    return 0;\n}\n", {"cobot_d"}),
    ("/* int cobot_e(void) { } */\n", set()),
])
def test_the_c_parser(source, expected):
    assert c_functions(source) == expected
