"""Hydra composition: every option composes, unknown keys are errors, every key is read."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import itertools
import re
import shutil
from pathlib import Path

import pytest
import yaml
from hydra.errors import ConfigCompositionException, HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from conftest import CONF_DIR, ROOT, compose_config


def _groups() -> dict[str, list[str]]:
    """Every config group under conf/ and its options (the YAML files in it)."""
    return {d.name: sorted(p.stem for p in d.glob("*.yaml"))
            for d in sorted(CONF_DIR.iterdir()) if d.is_dir() and any(d.glob("*.yaml"))}


def _defaults_keys(path: Path) -> list[str]:
    """The keys of ``path``'s defaults list; a plain entry naming a config of the same group (a
    system config built on another, ``- segway_sim``) contributes that config's keys."""
    entries = (yaml.safe_load(path.read_text()) or {}).get("defaults", []) or []
    keys = []
    for e in entries:
        if isinstance(e, str) and e != "_self_" and (path.parent / f"{e}.yaml").is_file():
            keys += _defaults_keys(path.parent / f"{e}.yaml")
        else:
            keys.append(next(iter(e)) if isinstance(e, dict) else e)
    return keys


def _default_groups() -> set[str]:
    """Groups selected by ``group=option``: named in conf/config.yaml's defaults list, or chosen by
    every system config for the whole config (``- /mpc@_global_.mpc: pendulum``)."""
    defaults = yaml.safe_load((CONF_DIR / "config.yaml").read_text())["defaults"]
    top = {next(iter(d)) for d in defaults if isinstance(d, dict) and not next(iter(d)).startswith("override")}
    chosen = [{k[1:].split("@")[0] for k in _defaults_keys(p) if isinstance(k, str) and "@_global_." in k}
              for p in (CONF_DIR / "system").glob("*.yaml")]
    return top | set.intersection(*chosen)


def _included_groups() -> set[str]:
    """Groups only ever included by other configs (``- /segway@params: ninebot``), never selected."""
    found = set()
    for path in CONF_DIR.rglob("*.yaml"):
        for key in _defaults_keys(path):
            if isinstance(key, str) and key.startswith("/") and "@" in key and "@_global_." not in key:
                found.add(key[1:].split("@")[0])
    return found


GROUPS = _groups()
IN_DEFAULTS = _default_groups()
INCLUDED = _included_groups()


def _select(group: str, option: str) -> str:
    return f"{group}={option}" if group in IN_DEFAULTS else f"+{group}={option}"


def test_groups_are_discovered():
    assert {"stage", "system", "model", "mpc"} <= set(GROUPS)
    assert {"collect", "cluster", "fit", "derive", "evaluate", "report", "all"} <= set(GROUPS["stage"])
    assert {"stage", "system", "model", "mpc"} <= IN_DEFAULTS


def _default_combos():
    """Combinations of the default groups' options in which every option of every group meets
    every option of every other group at least once (a pairwise covering array: 70 of the full
    product's 280 for 14 stages × 5 systems × 4 MPC tunings): greedily, the product's first
    combination covering the most pairs not yet covered, until none is left."""
    grouped = [[(g, o) for o in GROUPS[g]] for g in sorted(IN_DEFAULTS & set(GROUPS))]
    product = [tuple(c) for c in itertools.product(*grouped)]
    pairs = lambda combo: set(itertools.combinations(combo, 2))  # noqa: E731
    uncovered = set().union(*(pairs(c) for c in product))
    chosen = []
    while uncovered:
        best = max(product, key=lambda c: len(pairs(c) & uncovered))
        chosen.append(best)
        uncovered -= pairs(best)
    return chosen


def test_the_option_combinations_cover_every_pair():
    combos = _default_combos()
    full = list(itertools.product(*[[(g, o) for o in GROUPS[g]] for g in sorted(IN_DEFAULTS & set(GROUPS))]))
    every_pair = set().union(*(set(itertools.combinations(c, 2)) for c in full))
    assert set().union(*(set(itertools.combinations(c, 2)) for c in combos)) == every_pair
    assert len(combos) < len(full)


@pytest.mark.parametrize("combo", _default_combos(), ids=lambda c: ",".join(f"{g}={o}" for g, o in c))
def test_every_option_composes(combo):
    overrides = [_select(g, o) for g, o in combo]
    with compose_config(overrides) as cfg:
        plain = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    chosen = dict(combo)
    assert plain["stage"]["name"] == chosen["stage"]
    assert plain["system"]["name"] == chosen["system"]
    assert plain["mpc"]["horizon"] >= 1


@pytest.mark.parametrize(("group", "option"),
                         [(g, o) for g in sorted(set(GROUPS) - IN_DEFAULTS - INCLUDED) for o in GROUPS[g]])
def test_every_optional_group_composes(group, option):
    """Groups outside the defaults list (experiment) compose; an experiment pins its own system."""
    with compose_config([_select(group, option)]) as cfg:
        OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)


def test_included_groups_are_used_by_a_system():
    """Every include-only group (segway parameters) is pulled in by some system that composes."""
    assert "segway" in INCLUDED
    users = [s for s in GROUPS["system"] if "/segway@params" in (CONF_DIR / "system" / f"{s}.yaml").read_text()]
    assert users
    for system in users:
        with compose_config([f"system={system}"]) as cfg:
            assert cfg.system.params.m_b == pytest.approx(44.798)


def test_stage_all_chain_names_real_stages():
    from stages import STAGES

    with compose_config(["stage=all"]) as cfg:
        assert list(cfg.stage.chain) and set(cfg.stage.chain) <= set(STAGES)


# (`+model.restart=3` is not here: Hydra's explicit "+" force-adds a key even into a
# structured node, so it composes; that is Hydra's documented semantics for "+".)
@pytest.mark.parametrize("override", ["model.restart=3", "system.datasets.phase.perod=0.01", "mpc.horizn=5",
                                      "bogus=1", "mpc.qp.eps=1e-3", "model.restarts=many"])
def test_unknown_or_bad_override_raises(override):
    with pytest.raises((ConfigCompositionException, HydraException, OmegaConfBaseException)):
        with compose_config(["stage=fit", override]) as cfg:
            OmegaConf.to_container(cfg, resolve=True)


def test_known_override_applies():
    with compose_config(["stage=fit", "model.restarts=3", "system.datasets.phase.n=12"]) as cfg:
        assert cfg.model.restarts == 3 and cfg.system.datasets.phase.n == 12


def _conf_copy(tmp_path: Path) -> Path:
    dst = tmp_path / "conf"
    shutil.copytree(CONF_DIR, dst)
    return dst


@pytest.mark.parametrize(("file", "good", "bad"), [
    ("model/gp.yaml", "restarts: 5", "restart: 5"),
    ("system/pendulum.yaml", "    period: 0.01", "    perod: 0.01"),
    ("mpc/pendulum.yaml", "  eps_abs: 1.0e-6", "  eps_absolute: 1.0e-6"),
    ("stage/fit.yaml", "name: fit", "nme: fit"),
    ("model/gp.yaml", "max_iter: 200", "max_iter: lots"),
])
def test_misspelled_key_in_group_file_fails(tmp_path, file, good, bad):
    conf = _conf_copy(tmp_path)
    path = conf / file
    text = path.read_text()
    assert good in text, f"fixture out of date: {good!r} not in {file}"
    # the unchanged copy composes ...
    with compose_config(["stage=fit"], config_dir=conf) as cfg:
        OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    # ... the misspelt one does not
    path.write_text(text.replace(good, bad, 1))
    with pytest.raises((ConfigCompositionException, HydraException, OmegaConfBaseException)):
        with compose_config(["stage=fit"], config_dir=conf) as cfg:
            OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)


# --- every key is read --------------------------------------------------------------------------
# Allow-list, and why:
#   stage.description  documentation: shown by `--cfg job` for humans, read by no code.
# `hydra.*` is not in the composed job config at all (compose without return_hydra_config).
ALLOW = {"stage.description",
         # read as model.lengthscale_bounds[model.mean] (pipeline.config.lengthscale_bounds), by the mean's name
         "model.lengthscale_bounds.constant", "model.lengthscale_bounds.affine",
         "model.lengthscale_bounds.least_squares",
         # read as model.lengthscale_prior[mean] (pipeline.config.lengthscale_prior), likewise
         "model.lengthscale_prior.constant", "model.lengthscale_prior.affine", "model.lengthscale_prior.least_squares"}

# The code that may read a key: everything under pipeline/ and stages/ except the schema
# (pipeline/config.py declares every key, so it would match all of them).
SOURCES = {p.relative_to(ROOT).as_posix(): p.read_text()
           for d in ("pipeline", "stages") for p in sorted((ROOT / d).rglob("*.py"))
           if p != ROOT / "pipeline" / "config.py"}

# Nodes handed over whole as ``Dataclass(**node)``: their keys are read as that dataclass's
# fields, in the module that defines it (``settings.horizon``, ``self.s.trust_u``).
SPLAT = {"mpc": ("pipeline.mpc.controller", "MPCSettings"), "mpc.qp": ("pipeline.mpc.qp", "QPSettings")}


def _leaves(node, prefix=""):
    if isinstance(node, DictConfig):
        for key in node.keys():
            yield from _leaves(node._get_node(key), f"{prefix}{key}.")
    else:
        yield prefix.rstrip(".")


def _all_leaf_paths() -> list[str]:
    paths = set()
    for stage in GROUPS["stage"]:
        with compose_config([f"stage={stage}"]) as cfg:
            paths.update(_leaves(cfg))
    return sorted(paths)


try:
    LEAVES = _all_leaf_paths()
except Exception:  # noqa: BLE001 - reported by test_leaves_cover_the_config, not at collection
    LEAVES = []


def _parent(path: str) -> str:
    """The schema node a leaf belongs to; the entries of system.datasets share one schema."""
    parts = path.split(".")[:-1]
    if parts[:2] == ["system", "datasets"] and len(parts) == 3:
        parts[2] = "*"
    return ".".join(parts)


def _ambiguous() -> set[str]:
    """Leaf names that occur under two different schema nodes (model.kind, closed_loop.kind, ...)."""
    owners: dict[str, set[str]] = {}
    for path in LEAVES:
        owners.setdefault(path.rsplit(".", 1)[-1], set()).add(_parent(path))
    return {key for key, parents in owners.items() if len(parents) > 1}


def _read_plain(key: str, source: str) -> bool:
    """Attribute access ``.key`` (not a call) or item access ``["key"]``."""
    k = re.escape(key)
    return re.search(rf"\.{k}\b(?!\s*\()|\[\s*[\"']{k}[\"']\s*\]", source) is not None


def _aliases(parent: str, source: str) -> set[str]:
    """Names the source gives the parent node: its own name plus simple (tuple) assignments
    ``task = cfg.system.closed_loop``, ``phase_cfg, task = cfg.system.phase, ...``,
    ``ds = factories.dataset_config(cfg, name)``."""
    last = "cfg" if not parent else parent.split(".")[-1]
    names = {last}
    for lhs, rhs in re.findall(r"^\s*([\w ,]+?)\s*=\s*(.+?)\s*$", source, flags=re.M):
        for name, expr in zip([n.strip() for n in lhs.split(",")], [e.strip() for e in rhs.split(",")]):
            if parent.endswith(".*") and expr.startswith(("dataset_config(", "factories.dataset_config(")):
                names.add(name)
            elif last != "*" and re.search(rf"(^|\.){re.escape(last)}$", expr):
                names.add(name)
    return names


def _read_qualified(parent: str, key: str, source: str) -> bool:
    k = re.escape(key)
    for alias in _aliases(parent, source):
        a = re.escape(alias)
        if re.search(rf"\b{a}\.{k}\b(?!\s*\()|\b{a}\[\s*[\"']{k}[\"']\s*\]", source):
            return True
    return False


def test_leaves_cover_the_config():
    assert {"model.restarts", "system.datasets.phase.n", "mpc.qp.eps_abs", "system.params.mass",
            "paths.data", "seed"} <= set(LEAVES)


def test_key_read_check_is_discriminating():
    """The checker itself: a qualified read counts only for its own node."""
    src = "task = cfg.system.closed_loop\nif task.kind == 1: pass\nm = cfg.model\n"
    assert _read_qualified("system.closed_loop", "kind", src)
    assert not _read_qualified("model", "kind", src)
    assert _read_qualified("model", "kind", src + "print(m.kind)\n")
    assert not _read_plain("restarts", "def restarts(): pass\nx.restarts()")


@pytest.mark.parametrize("path", LEAVES)
def test_every_config_key_is_read(path):
    if path in ALLOW:
        pytest.skip("allow-listed: " + path)
    key, parent = path.rsplit(".", 1)[-1], _parent(path)
    if parent in SPLAT:
        module, cls = SPLAT[parent]
        target = getattr(importlib.import_module(module), cls)
        assert key in {f.name for f in dataclasses.fields(target)}, f"'{path}' is not a field of {cls}"
        source = Path(inspect.getsourcefile(target)).read_text()
        assert _read_plain(key, source), f"{cls}.{key} (from config '{path}') is never read in {module}"
        return
    if key in _ambiguous():
        readers = [f for f, src in SOURCES.items() if _read_qualified(parent, key, src)]
    else:
        readers = [f for f, src in SOURCES.items() if _read_plain(key, src)]
    assert readers, f"config key '{path}' is read nowhere in pipeline/ or stages/ (dead key?)"


# --- choices are enums, ranges are checked (pipeline.config.check) ------------------------------
from pipeline import config as schema  # noqa: E402
from pipeline.errors import ConfigError  # noqa: E402

# str-typed keys that hold free text (names, paths, columns, topics), not one of a fixed set.
# closed_loop.models / robustness.models hold choices but stay strings (an unquoted `true` is a
# bool there); check() validates them against schema.MODEL_NAMES.
FREE_TEXT = {"StageConfig.description", "LogSignalConfig.column", "LogSignalConfig.topic", "LogSignalConfig.field",
             "LogsConfig.files", "LogsConfig.time_column", "DatasetConfig.gp_inputs", "DatasetConfig.gp_outputs",
             "PhaseConfig.dataset", "ClosedLoopConfig.dataset", "ClosedLoopConfig.models", "TwinConfig.outputs",
             "RobustnessConfig.dataset", "RobustnessConfig.models", "OfflineConfig.files", "OfflineConfig.datasets",
             "SystemConfig.name", "PathsConfig.data",
             "PathsConfig.reports", "PathsConfig.collect_from", "ReportConfig.sweep", "ReportConfig.site_order",
             "AblationsConfig.pendulum_curve", "AblationsConfig.pendulum_designs", "AblationsConfig.push_sweep",
             "AblationsConfig.segway_curve", "AblationsConfig.segway_curve_system", "AblationsConfig.push_system", "BenchConfig.output",
             "AblationsConfig.segway_excitation", "AblationsConfig.segway_selection",
             # import paths of plug-ins (checked when located), coordinate and state names
             "SystemConfig.model", "SystemConfig.plant", "SystemConfig.report", "SystemConfig.states",
             "SystemConfig.inputs", "SystemConfig.angle_states", "ClosedLoopConfig.position", "ClosedLoopConfig.pitch",
             # a URDF file or import path, a pose function's import path, joint: state names (robot_description)
             "RobotConfig.urdf", "RobotConfig.pose", "RobotConfig.joints",
             # hold | goals (TaskKind) or a plug-in task's import path: checked by schema.check
             "ClosedLoopConfig.kind"}


def _value_types(hint) -> set:
    """The types a field's values take: through Optional, list elements and dict values."""
    import typing

    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is dict:
        return _value_types(args[1])
    if args:
        return set().union(*(_value_types(a) for a in args))
    return {hint}


def _schema_fields(cls=schema.Config, seen=None):
    """(Class.field, value types) of every field of the schema's dataclasses, nested ones included."""
    import typing

    seen = set() if seen is None else seen
    if cls in seen:
        return
    seen.add(cls)
    for name, hint in typing.get_type_hints(cls).items():
        types = _value_types(hint)
        yield f"{cls.__name__}.{name}", types
        for t in types:
            if dataclasses.is_dataclass(t):
                yield from _schema_fields(t, seen)


def test_every_choice_valued_key_is_an_enum():
    """A new str key must be free text (listed above) or an Enum of its choices."""
    texts = {key for key, types in _schema_fields() if str in types}
    assert texts == FREE_TEXT, f"str keys not declared free text: {sorted(texts - FREE_TEXT)}; stale: {sorted(FREE_TEXT - texts)}"
    enums = {key for key, types in _schema_fields() if any(isinstance(t, type) and issubclass(t, schema.StrEnum)
                                                             for t in types)}
    assert {"MPCConfig.candidate", "MPCConfig.qp_form", "DatasetConfig.method", "DatasetConfig.cluster", "BenchConfig.fast_form",
            "StageConfig.name"} <= enums


def test_a_task_kind_typo_is_a_config_error_naming_the_key():
    """kind takes hold | goals or an import path: a bare typo is refused by the check, not run."""
    with compose_config(["stage=evaluate", "system.closed_loop.kind=hld"]) as cfg:
        with pytest.raises(ConfigError, match=re.escape("system.closed_loop.kind: 'hld' is neither hold | goals")):
            schema.check(cfg)


def test_enum_choices_are_the_codes_registries():
    from pipeline.mpc.controller import QP_FORMS
    from stages import STAGES
    from stages.collect import METHODS

    assert set(schema.QPForm) == set(QP_FORMS)
    assert set(schema.StageName) == {*STAGES, "all"}
    assert set(schema.DatasetMethod) == {*METHODS, "logs"}
    assert all(member.name == member.value for enum in (schema.QPForm, schema.Candidate, schema.StageName)
               for member in enum)  # OmegaConf looks members up by name; dicts keyed by str find them
    assert schema.Candidate.rollout == "rollout" and {"sparse": 1}[schema.QPForm.sparse] == 1


@pytest.mark.parametrize("override", ["mpc.candidate=rolout", "mpc.qp_form=condensd",
                                      "system.datasets.phase.method=unifrom",
                                      "system.datasets.phase.cluster=agglo",
                                      "bench.fast_form=dense", "stage.name=fitt", "stage.chain=[fit,fitt]"])
def test_a_choice_typo_fails_composition(override):
    with pytest.raises((ConfigCompositionException, HydraException, OmegaConfBaseException)):
        with compose_config(["stage=fit", override]) as cfg:
            OmegaConf.to_container(cfg, resolve=True)


@pytest.mark.parametrize("overrides", [[f"system={s}", f"stage={st}"] for s in GROUPS["system"] for st in ("fit", "all")]
                         + [[_select("experiment", e)] for e in GROUPS.get("experiment", [])],
                         ids=lambda o: ",".join(o))
def test_shipped_configs_pass_the_checks(overrides):
    with compose_config(overrides) as cfg:
        schema.check(cfg)


# (overrides on system=pendulum unless a system is named, the key the one-line error names)
BAD_VALUES = [
    (["system.physics_dt=0"], "system.physics_dt"),
    (["system.datasets.swingup.period=0"], "system.datasets.swingup.period"),
    (["system.datasets.swingup.period=-0.05"], "system.datasets.swingup.period"),
    (["system.datasets.swingup.period=0.05005"], "system.datasets.swingup.period"),  # off the 1e-4 s grid
    (["system.datasets.swingup.n=0"], "system.datasets.swingup.n"),
    (["system.datasets.swingup.state_low=[0.0]"], "system.datasets.swingup.state_low"),
    (["system.datasets.swingup.input_low=[0.7]"], "system.datasets.swingup.input_low[0]"),
    (["system.datasets.swingup.gp_inputs=[theta,speed]"], "system.datasets.swingup.gp_inputs"),
    (["system.datasets.swingup.cluster=agglomerative"], "system.datasets.swingup.n_clusters"),
    (["system.datasets.swingup.cluster=agglomerative", "system.datasets.swingup.n_clusters=35"],
     "system.datasets.swingup.n_clusters"),
    (["system.phase.grid=0"], "system.phase.grid"),
    (["system.phase.dataset=nosuch"], "system.phase.dataset"),
    (["system.closed_loop.x0=[0.0]"], "system.closed_loop.x0"),
    (["system.closed_loop.duration_s=0"], "system.closed_loop.duration_s"),
    (["system.closed_loop.tolerance=[0.05,-0.2]"], "system.closed_loop.tolerance[1]"),
    (["system.closed_loop.models=[gp,tru]"], "system.closed_loop.models"),
    (["system.closed_loop.true_model_substeps=0"], "system.closed_loop.true_model_substeps"),
    (["system.closed_loop.kind=goals", "system.closed_loop.goals=[[1.0,0.0]]"], "system.closed_loop.position"),
    (["mpc.horizon=0"], "mpc.horizon"),
    (["mpc.Q=[1.0]"], "mpc.Q"),
    (["mpc.R=[-0.01]"], "mpc.R[0]"),
    (["mpc.Q_f=[100.0,nan]"], "mpc.Q_f"),
    (["mpc.u_lo=[0.5]", "mpc.u_hi=[-0.5]"], "mpc.u_lo[0]"),
    (["mpc.u_lo=[-0.6,-0.6]", "mpc.u_hi=[0.6,0.6]"], "mpc.u_lo"),
    (["mpc.x_lo=[1.0,1.0]", "mpc.x_hi=[0.0,2.0]"], "mpc.x_lo[0]"),
    (["mpc.trust_u=0"], "mpc.trust_u"),
    (["mpc.first_step_iterations=0"], "mpc.first_step_iterations"),
    (["mpc.qp.eps_abs=-1e-6"], "mpc.qp.eps_abs"),
    (["mpc.qp.max_iter=0"], "mpc.qp.max_iter"),
    (["model.restarts=0"], "model.restarts"),
    (["model.max_iter=0"], "model.max_iter"),
    (["model.workers=0"], "model.workers"),
    (["model.noise_floor=0"], "model.noise_floor"),
    (["bench.steps=0"], "bench.steps"),
    (["bench.N=[10,0]"], "bench.N[1]"),
    (["report.dpi=0"], "report.dpi"),
    (["seed=-1"], "seed"),
    (["stage=all", "stage.chain=[collect,all]"], "stage.chain"),
    (["system.name=../../x"], "system.name"),
    (["system.name=/tmp/x"], "system.name"),
    (["system.name=a.b"], "system.name"),
    (["system=segway_hw", "system.logs.time_scale=0"], "system.logs.time_scale"),
    (["system=segway_hw", "system.logs.max_gap_s=0.1"], "system.logs.max_gap_s"),
    (["system=segway_hw", "system.logs.plausible.psi=[1.5,-1.2]"], "system.logs.plausible.psi"),
    (["system=segway_hw", "+system.logs.plausible.pitch=[0.0,1.0]"], "system.logs.plausible"),
    (["system.plant=analytc"], "system.plant"),
    (["system.model=pendulm"], "system.model"),
    (["system.model=pipeline.systems.pendulum.Pendulm"], "system.model"),
    (["system.model=pipeline.plants.base.Plant"], "system.model"),
    (["~system.params.mass"], "system.model"),
    (["system.model=null"], "system.states"),
    (["system.model=null", "system.states=[theta,theta_dot]", "system.inputs=[u]"], "system.closed_loop.models"),
    (["system.model=null", "system.states=[theta,theta_dot]", "system.inputs=[u]", "system.plant=analytic"],
     "system.plant"),
    (["system.plant=null"], "system.plant"),
    (["system=segway_hw", "system.plant=analytic"], "system.plant_args"),
    (["system=segway_hw", "system.sensor_noise_std=[0.001]"], "system.sensor_noise_std"),
    (["system=segway_sim", "system.closed_loop.pitch=pitch"], "system.closed_loop.pitch"),
    (["system=segway_sim", "system.closed_loop.position=[X]"], "system.closed_loop.position"),
    (["system=segway_hw", "system.twin.outputs=[../escape.csv]"], "system.twin.outputs[0]"),
    (["system=segway_hw", "system.twin.outputs=[/tmp/abs_bag]"], "system.twin.outputs[0]"),
    (["system=segway_hw", "system.datasets.move_forward.n_clusters=20000"], "system.datasets.move_forward.n_clusters"),
    (["system=segway_hw", "system.robustness.push_duration=0"], "system.robustness.push_duration"),
    (["system=segway_sim", "mpc.u_hi=[6.0]"], "mpc.u_hi"),
    (["system=segway_sim", "system.closed_loop.models=[gp,gp_residual]"], "system.closed_loop.models"),
    (["system=segway_hw", "system.residual_gp=false"], "system.closed_loop.models"),
    (["system=segway_hw", "system.closed_loop.models=[gp]", "system.residual_gp=false"], "system.robustness.models"),
    (["system.model=null", "system.states=[theta,theta_dot]", "system.inputs=[u]", "system.closed_loop.models=[gp]",
      "system.residual_gp=true"], "system.residual_gp"),
]


@pytest.mark.parametrize(("overrides", "key"), BAD_VALUES, ids=lambda v: ",".join(v) if isinstance(v, list) else v)
def test_a_bad_value_is_one_config_error_naming_its_key(overrides, key):
    with compose_config(["stage=fit", *overrides]) as cfg:
        with pytest.raises(ConfigError) as err:
            schema.check(cfg)
    message = str(err.value)
    assert message.startswith(f"{key}: ") and "\n" not in message, message


@pytest.mark.parametrize("override", ["system.physics_dt=???", "mpc.horizon=???", "system.closed_loop.x0=???"])
def test_a_missing_mandatory_value_names_its_key(override):
    with compose_config(["stage=fit", override]) as cfg:
        with pytest.raises(OmegaConfBaseException) as err:
            schema.check(cfg)
    assert err.value.full_key == override.split("=")[0]
