"""dvc.yaml names, for every stage, all the project code the stage runs.

A module a stage imports but does not list would let a change to it leave dvc.lock calling the
stage's outputs current while they come from other code. The closure of a stage's code is found
statically: the imports (also inside functions) of ``python -m pipeline``, the stage's module
``stages/<stage>.py`` (run_stage imports it by name), and the import paths the system's config
names (``system.model``, ``system.plant`` for the stages that build a plant, ``system.report`` for
the report), each with the packages' ``__init__.py`` files. Every file in it must be a dep or under
a dep folder.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "stages")
PLANT_STAGES = {"collect", "evaluate", "robustness", "twin_logs", "bench"}  # the stages that call make_plant
DEFAULT_REPORT = "stages.report_generic"


def _module_file(name: str) -> Path | None:
    """The file of project module ``name`` (a package: its __init__.py), or None if not ours."""
    if name.split(".")[0] not in PACKAGES:
        return None
    base = ROOT.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _with_packages(name: str) -> list[Path]:
    """``name``'s file and the __init__.py of every package above it (importing runs them)."""
    parts = name.split(".")
    files = [_module_file(".".join(parts[:i])) for i in range(1, len(parts) + 1)]
    return [f for f in files if f is not None]


def _imported_modules(path: Path) -> set[str]:
    """Absolute names of the modules ``path`` imports anywhere in its body."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name == "__init__.py":
        package = package.rsplit(".", 1)[0] + ".__init__"
    names = set()
    tree = ast.parse(path.read_text())
    lazy = [f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == "__getattr__"]
    skipped = {id(n) for f in lazy for n in ast.walk(f)}  # a package's lazy re-exports (pipeline.api) do not run
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:-node.level]
                base = ".".join([*anchor, base] if base else anchor)
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)  # `from pkg import module`
    return names


def code_closure(modules: list[str]) -> set[Path]:
    todo = [f for m in modules for f in _with_packages(m)]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        for name in _imported_modules(path):
            todo.extend(f for f in _with_packages(name) if f not in seen)
    return seen


def _stages():
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for key, stage in spec.items():
        match = re.fullmatch(r"python -m pipeline stage=(\w+) system=(\w+)(?: .*)?", stage["cmd"])
        if match:
            yield key, match.group(1), match.group(2), [d for d in stage["deps"] if isinstance(d, str)]


def _entry_modules(stage: str, system: str) -> list[str]:
    sc = yaml.safe_load((ROOT / "conf" / "system" / f"{system}.yaml").read_text())
    modules = ["pipeline.__main__", f"stages.{stage}"]
    if sc.get("model"):
        modules.append(sc["model"].rsplit(".", 1)[0])
    plant = sc.get("plant")
    if stage in PLANT_STAGES and plant and "." in plant:
        modules.append(plant.rsplit(".", 1)[0])
    if stage == "report":
        modules.append(sc.get("report") or DEFAULT_REPORT)
    return modules


STAGES = list(_stages())


def test_every_pipeline_stage_of_dvc_yaml_is_checked():
    assert len(STAGES) >= 20, [s[0] for s in STAGES]


@pytest.mark.parametrize("key, stage, system, deps", STAGES, ids=[s[0] for s in STAGES])
def test_a_stage_lists_every_module_it_runs(key, stage, system, deps):
    covered = [ROOT / d for d in deps]
    missing = sorted(str(f.relative_to(ROOT)) for f in code_closure(_entry_modules(stage, system))
                     if not any(f == d or d in f.parents for d in covered))
    assert not missing, f"dvc.yaml stage {key} runs but does not list: {missing}"
