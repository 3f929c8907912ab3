"""CI, before `dvc repro`: the committed dvc.lock must describe the committed code and configs.

`dvc status --json` on a clean clone lists, per stage, the dependencies whose hash differs from
dvc.lock. A code or config dependency that differs ("modified", "new", a changed params key, a
changed command) means the committed reports were not produced by the committed code: fail.
Data dependencies that a clean clone lacks ("deleted": stage outputs DVC regenerates) are fine.
"""

from __future__ import annotations

import json
import subprocess
import sys


def stale(status: dict) -> list[str]:
    """'<stage>: <dependency> <state>' for every dependency that is not just absent."""
    out = []
    for stage, entries in status.items():
        for entry in entries if isinstance(entries, list) else [entries]:
            if not isinstance(entry, dict):
                out.append(f"{stage}: {entry}")
                continue
            if "changed command" in entry:
                out.append(f"{stage}: command changed")
            for path, state in entry.get("changed deps", {}).items():
                if state != "deleted":
                    out.append(f"{stage}: {path} {state}")
    return out


def main() -> int:
    proc = subprocess.run([sys.executable, "-m", "dvc", "status", "--json"], capture_output=True, text=True,
                          check=True)
    problems = stale(json.loads(proc.stdout or "{}"))
    for line in problems:
        print(f"ci: dvc.lock is stale: {line}", file=sys.stderr)
    if problems:
        print("ci: the committed reports do not come from the committed code; run `make reproduce` and commit "
              "dvc.lock and reports/", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
