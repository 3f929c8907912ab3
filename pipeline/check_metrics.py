"""Compare a regenerated metrics.json with the committed one, within stated tolerances.

    python -m pipeline.check_metrics EXPECTED.json ACTUAL.json

Rules (first match wins, keys are dotted paths):

- ``timing.*`` is skipped: wall-clock step times differ on every run.
- booleans, strings, ``None`` and integers must be equal (counts, success flags), except
  ``*.qp_not_solved`` which may differ by 2.
- ``*one_step_error``: relative tolerance 0.5 (a closed loop amplifies last-bit differences).
- every other number: relative tolerance 0.05 (plus 1e-9 absolute).

Exit status 1 and one line per difference when anything is out of tolerance.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

DEFAULT_RTOL = 0.05
LOOSE_RTOL = 0.5


def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, dict):
        out = {}
        for key, value in obj.items():
            out.update(_flatten(value, f"{prefix}{key}."))
        return out
    if isinstance(obj, list):
        out = {}
        for i, value in enumerate(obj):
            out.update(_flatten(value, f"{prefix}{i}."))
        return out
    return {prefix[:-1]: obj}


def compare(expected: dict, actual: dict) -> list[str]:
    """Differences beyond tolerance, as human-readable lines (empty when they agree)."""
    exp, act = _flatten(expected), _flatten(actual)
    problems = []
    for key in sorted(set(exp) | set(act)):
        if key.startswith("timing."):
            continue
        if key not in act:
            problems.append(f"{key}: missing in the regenerated metrics")
            continue
        if key not in exp:
            problems.append(f"{key}: new key, not in the committed metrics")
            continue
        e, a = exp[key], act[key]
        if isinstance(e, bool) or isinstance(a, bool) or e is None or a is None or isinstance(e, str):
            ok = e == a
        elif key.endswith("qp_not_solved"):
            ok = abs(a - e) <= 2
        elif isinstance(e, int) and isinstance(a, int):
            ok = e == a
        else:
            rtol = LOOSE_RTOL if key.endswith("one_step_error") else DEFAULT_RTOL
            ok = math.isclose(a, e, rel_tol=rtol, abs_tol=1e-9)
        if not ok:
            problems.append(f"{key}: committed {e!r}, regenerated {a!r}")
    return problems


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m pipeline.check_metrics EXPECTED.json ACTUAL.json", file=sys.stderr)
        return 2
    with open(argv[0]) as f_exp, open(argv[1]) as f_act:
        problems = compare(json.load(f_exp), json.load(f_act))
    for line in problems:
        print(f"metrics differ: {line}")
    if not problems:
        print(f"metrics agree: {argv[1]} matches {argv[0]} within tolerance")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
