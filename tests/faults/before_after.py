"""Run the FMU fault cases of test_fmu_faults.py against a directory of FMUs and print,
per case, what happened (for the before/after table of issue 10).

Usage: ``python tests/faults/before_after.py MODELS [--leaks]``; ``--leaks`` adds the
full-count leak measurements (20,000 fmi2GetFMUstate, 3,000 instantiate/free cycles).
"""

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from test_fmu_faults import CASES, START, drive, errors  # noqa: E402


def outcome(code, reports, check):
    if code != 0:
        return f"exit {code} after {len(reports)} calls"
    last = reports[-1] if reports else {}
    verdict = "PASS" if _safe(check, reports) else "FAIL"
    text = errors(last)[:1] or [m for _, m in last.get("log", [])][:1]
    return f"{verdict}; statuses {[r['status'] for r in reports]}; {text[0][:90] if text else ''}"


def _safe(check, reports):
    try:
        return bool(check(reports))
    except Exception:
        return False


def main():
    models = Path(sys.argv[1])
    for case, (keys, actions, subdirs, check) in CASES.items():
        with tempfile.TemporaryDirectory() as tmp:
            try:
                code, reports, _ = drive(models, Path(tmp), keys, actions, subdirs, timeout=120)
            except Exception as exc:  # a hung host
                code, reports = type(exc).__name__, []
            print(f"{case}: {outcome(code, reports, check)}", flush=True)
    if "--leaks" in sys.argv:
        for fmu, kind, warm, count in (("JibCobot.fmu", "get_state", 200, 20000),
                                       ("Operator.fmu", "cycle", 30, 3000)):
            with tempfile.TemporaryDirectory() as tmp:
                actions = (START if kind == "get_state" else []) + [
                    ["repeat", kind, warm], ["repeat", kind, count]]
                code, reports, _ = drive(models, Path(tmp), {"a": fmu}, actions, timeout=1800)
                print(f"{kind} x {count}: exit {code}; {reports[-1]['value'] if reports else None}",
                      flush=True)


if __name__ == "__main__":
    main()
