"""CI, after `dvc repro`: a collaborator pulls the results instead of recomputing them.

What a team relies on (README, "Sharing results"): `dvc push` from the machine that reproduced,
then, in a fresh clone of the same commit, `dvc pull` restores every stage output (the sweeps'
included), `dvc status` is clean and `dvc repro` runs nothing. Checked here end to end with a
local-directory remote (an S3 or SSH remote is the same commands with another URL):

1. this checkout's outputs are pushed to a temporary remote (named in `.dvc/config.local`,
   git-ignored, removed afterwards: the committed `.dvc/config` is not touched);
2. the repository is cloned; what reproduction rewrote in this checkout (`dvc.lock`, reports) is
   copied over, as the collaborator would get it in the pushed commit;
3. the clone pulls, and must show a clean `dvc status`, a `dvc repro` that reproduces nothing,
   and every output of `dvc.lock` byte-identical to this checkout's (files `.dvcignore` leaves
   out of every output, the wall-clock step times, and empty folders, which DVC does not version,
   are not pushed and not compared).

Run it after a reproduction: `.venv/bin/python .ci/check_sharing.py`.
"""

from __future__ import annotations

import filecmp
import fnmatch
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

REMOTE = "share_check"
ROOT = Path(__file__).resolve().parent.parent


def dvc(*args: str, cwd: Path) -> str:
    proc = subprocess.run([sys.executable, "-m", "dvc", *args], cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"ci: sharing: `dvc {' '.join(args)}` failed in {cwd}:\n{proc.stdout}{proc.stderr}")
    return proc.stdout


def git(*args: str, cwd: Path) -> list[str]:
    out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines() if line]


def outputs(root: Path) -> list[str]:
    """Every stage output path named in root's dvc.lock."""
    lock = yaml.safe_load((root / "dvc.lock").read_text())
    return sorted({out["path"] for stage in lock["stages"].values() for out in stage.get("outs", [])})


def dvcignored() -> list[str]:
    """The name patterns of .dvcignore (files DVC leaves out of every output: never pushed)."""
    lines = (ROOT / ".dvcignore").read_text().splitlines() if (ROOT / ".dvcignore").exists() else []
    return [ln.strip().rstrip("/") for ln in lines if ln.strip() and not ln.startswith("#")]


def _ignored(name: str, ignore: list[str]) -> bool:
    return any(fnmatch.fnmatch(name, p) for p in ignore)


def _holds_files(*paths: Path, ignore: list[str] = ()) -> bool:
    """Whether any of ``paths`` is a file or a tree with a file in it, names matching ``ignore``
    left out (DVC versions no empty folders, e.g. a multirun's per-job Hydra folders, nor a folder
    holding only ignored files, e.g. a sweep's .hydra/multirun.yaml: they are not pulled and not
    compared)."""
    def kept(f: Path) -> bool:
        return f.is_file() and not _ignored(f.name, ignore)

    return any(kept(p) or (p.is_dir() and any(kept(f) for f in p.rglob("*"))) for p in paths)


def differences(a: Path, b: Path, ignore: list[str]) -> list[str]:
    """Paths under a and b (files or trees) whose bytes or listings differ, names matching
    ``ignore`` (fnmatch patterns) left out."""
    if not a.exists():
        return [f"{a} (in dvc.lock, missing here)"]
    if a.is_file() or b.is_file():
        return [] if a.is_file() and b.is_file() and filecmp.cmp(a, b, shallow=False) else [str(a)]
    cmp = filecmp.dircmp(a, b, ignore=[])
    keep = [n for n in cmp.left_only + cmp.right_only + cmp.funny_files
            if not _ignored(n, ignore) and _holds_files(a / n, b / n, ignore=ignore)]
    out = [str(a / n) for n in keep]
    _, mismatch, errors = filecmp.cmpfiles(a, b, cmp.common_files, shallow=False)
    out += [str(a / n) for n in mismatch + errors if not _ignored(n, ignore)]
    for sub in cmp.common_dirs:
        if not _ignored(sub, ignore):
            out += differences(a / sub, b / sub, ignore)
    return out


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="diffgp-share-") as tmp:
        remote, clone = Path(tmp) / "remote", Path(tmp) / "clone"
        dvc("remote", "add", "--local", "--force", REMOTE, str(remote), cwd=ROOT)
        try:
            dvc("push", "-q", "-r", REMOTE, cwd=ROOT)
        finally:
            dvc("remote", "remove", "--local", REMOTE, cwd=ROOT)
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        rewritten = git("-c", "core.quotePath=false", "diff", "--name-only", "HEAD", cwd=ROOT) + git(
            "-c", "core.quotePath=false", "ls-files", "--others", "--exclude-standard", cwd=ROOT)
        for rel in rewritten:
            if (ROOT / rel).is_file():
                (clone / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(ROOT / rel, clone / rel)
            elif (clone / rel).is_file():  # deleted here: deleted in the collaborator's commit too
                (clone / rel).unlink()
        dvc("remote", "add", "--local", REMOTE, str(remote), cwd=clone)
        dvc("pull", "-q", "-r", REMOTE, cwd=clone)
        status = json.loads(dvc("status", "--json", cwd=clone) or "{}")
        if status:
            print(f"ci: sharing: `dvc status` after `dvc pull` is not clean:\n{json.dumps(status, indent=1)}",
                  file=sys.stderr)
            return 1
        repro = dvc("repro", "--dry", cwd=clone)  # what `dvc repro` would run, without running it
        if "Running stage" in repro:
            print(f"ci: sharing: `dvc repro` after `dvc pull` would run stages:\n{repro}", file=sys.stderr)
            return 1
        paths, ignore = outputs(ROOT), dvcignored()
        diff = [d for p in paths for d in differences(ROOT / p, clone / p, ignore)]
        if diff:
            print("ci: sharing: pulled outputs differ from the pushed ones:\n  " + "\n  ".join(diff[:20]),
                  file=sys.stderr)
            return 1
        files = sum(1 for p in paths for f in ([clone / p] if (clone / p).is_file() else (clone / p).rglob("*"))
                    if f.is_file() and not any(_ignored(part, ignore) for part in f.parts))
        print(f"ci: sharing: dvc push, then dvc pull in a fresh clone: {len(paths)} outputs ({files} files) "
              "identical, dvc status clean, dvc repro ran nothing")
    return 0


if __name__ == "__main__":
    sys.exit(main())
