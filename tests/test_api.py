"""The Python API (pipeline/api.py) against the code the stages run, and the packaged install.

- ``api.fit`` on arrays is the fit stage on the same points (hyperparameters, record, predictions);
- ``affine`` is predict's derivative (central differences), ``continuous`` its exact
  sample-and-hold ODE (the block exponential gives back A, B, C);
- ``variance`` is non-negative, at most the noise at training points, the prior far away;
- save / load round-trips exactly, and ``load_model`` reads the stage's artifact;
- ``Controller.step`` is LTVMPC as ``run_closed_loop`` drives it, step for step over a swing-up;
  its settings are the stages' for every conf/mpc file, and a typo in them is an error;
- the ``diffgp`` console script and, in a slow test, a wheel that carries conf/.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from conftest import CONF_DIR, ROOT, central_jacobian, compose_config, pendulum, rk4_transitions

from pipeline import api
from pipeline.closed_loop import run_closed_loop
from pipeline.errors import ConfigError
from pipeline.plants.analytic import AnalyticPlant
from pipeline.records import GPModel, Transitions
from pipeline.tasks import HoldTask

PERIOD = 0.05
NAMES = {"state_names": ("theta", "theta_dot"), "input_names": ("u",), "angle_states": ("theta",)}
# Also the stage's, through model.* overrides. The noise floor is raised from 1e-8: on 40 noise-free
# points the fit's near-polynomial lengthscales make cond(K) ~ 1e12, and predict's rounding (~1e-9)
# would swamp the finite differences; at 1e-5 it is ~1e9 and they agree to ~2e-7.
SETTINGS = {"restarts": 2, "max_iter": 60, "noise_floor": 1e-5, "seed": 0}
X0, TARGET = np.array([-np.pi, 0.0]), np.array([0.0, 0.0])


@pytest.fixture(scope="module")
def data():
    """40 swing-up transitions of the RK4 pendulum at the control period (u ~ U(−0.6, 0.6))."""
    return rk4_transitions(40, PERIOD, np.random.default_rng(0), [-np.pi, -5.0], [np.pi, 5.0], [-0.6], [0.6])


@pytest.fixture(scope="module")
def model(data):
    return api.fit(*data, PERIOD, **NAMES, **SETTINGS)


def _points(n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    return rng.uniform([-np.pi, -5.0], [np.pi, 5.0], (n, 2)), rng.uniform(-0.6, 0.6, (n, 1))


def test_fit_equals_the_fit_stage(tmp_path, data, model):
    """The stage on the same points: same training set, hyperparameters and predictions."""
    from stages import factories
    from stages import fit as fit_stage

    overrides = ["stage=fit", "system=pendulum", f"paths.data={tmp_path}", "model.workers=1",
                 *(f"model.{key}={SETTINGS[key]}" for key in ("restarts", "max_iter", "noise_floor"))]
    with compose_config(overrides) as cfg:
        catalog = factories.catalog(cfg)
        phase = rk4_transitions(10, 0.01, np.random.default_rng(2), [-np.pi, -5.0], [np.pi, 5.0], [0.0], [0.0])
        for name, (x, u, x_next) in (("phase", phase), ("swingup", data)):
            for path in (catalog.transitions(name), catalog.clustered(name)):  # collected: what gp_select scores on
                Transitions(x, u, x_next, np.arange(len(x))).write(path, config={})
        fit_stage.run(cfg)
        path = catalog.gp_model("swingup")
    stage = GPModel.read(path)
    mine = model.record
    np.testing.assert_array_equal(mine.s, stage.s)
    np.testing.assert_array_equal(mine.y, stage.y)
    assert set(mine.meta) == set(stage.meta)  # one function writes both
    for key in ("gp_inputs", "input_index", "output_index", "kinematics", "state_names", "input_names", "period"):
        assert mine.meta[key] == stage.meta[key], key
    for key, value in stage.meta["hypers"].items():
        np.testing.assert_allclose(mine.meta["hypers"][key], value, rtol=1e-12, atol=0, err_msg=key)
    for key in ("y_mean", "y_std", "neg_mll_per_point"):
        np.testing.assert_allclose(mine.meta[key], stage.meta[key], rtol=1e-12, atol=0, err_msg=key)
    loaded = api.load_model(path)  # the stage's artifact through the API
    assert loaded.angle_states == ("theta",) and loaded.learned_states == ("theta", "theta_dot")
    x, u = _points(50)
    np.testing.assert_allclose(model.predict(x, u), loaded.predict(x, u), rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.predict(x, u), stage.dynamics().predict(x, u), rtol=0, atol=1e-12)


def test_affine_is_the_derivative_of_predict(model):
    x, u = _points(6)
    A, B, C = model.affine(x, u)
    assert A.shape == (6, 2, 2) and B.shape == (6, 2, 1) and C.shape == (6, 2)
    jac = central_jacobian(lambda z: model.predict(z[:, :2], z[:, 2:]), np.hstack([x, u]), 1e-3)
    np.testing.assert_allclose(A, jac[:, :, :2], rtol=0, atol=2e-6)
    np.testing.assert_allclose(B, jac[:, :, 2:], rtol=0, atol=2e-6)
    at = (A @ x[..., None])[..., 0] + (B @ u[..., None])[..., 0] + C
    np.testing.assert_allclose(at, model.predict(x, u), rtol=0, atol=1e-12)
    # One point: no batch axis. Another batch shape rounds the products differently, and the mean
    # carries cond(K) ~ 1e9 times the rounding: 1e-11 apart here.
    one = model.affine(x[0], u[0])
    for a, b in zip(one, (A[0], B[0], C[0])):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.predict(x[0], u[0][0]), model.predict(x, u)[0], rtol=0, atol=1e-9)


def test_continuous_flows_back_to_the_discrete_model(model):
    """exp([[A_c, B_c, C_c], [0, 0, 0]] T) = [[A, B, C], [0, I, 0]]: the held input's exact flow."""
    x, u = _points(4, seed=3)
    A, B, C = model.affine(x, u)
    A_c, B_c, C_c = model.continuous(x, u)
    for i in range(4):
        M = np.zeros((4, 4))
        M[:2, :2], M[:2, 2:3], M[:2, 3] = A_c[i], B_c[i], C_c[i]
        E = scipy.linalg.expm(M * PERIOD)
        np.testing.assert_allclose(E[:2, :2], A[i], rtol=0, atol=1e-10)
        np.testing.assert_allclose(E[:2, 2:3], B[i], rtol=0, atol=1e-10)
        np.testing.assert_allclose(E[:2, 3], C[i], rtol=0, atol=1e-10)


def test_variance_is_noise_at_the_data_and_the_prior_far_away(data, model):
    x, u, _ = data
    post = model.posterior
    noise = (post.hypers.noise * post.y_std**2).numpy()
    prior = (post.hypers.outputscale * post.y_std**2).numpy()
    grid_x, grid_u = _points(200, seed=4)
    assert (model.variance(grid_x, grid_u) >= 0).all()
    at_data = model.variance(x, u)
    assert at_data.shape == (len(x), 2)
    assert (at_data <= noise * (1 + 1e-6) + 1e-12 * prior).all()  # σ_f² σ_n² / (σ_f² + σ_n²) at most
    with_noise = model.variance(x, u, noise=True)
    assert (with_noise >= noise).all() and (with_noise <= 2 * noise * (1 + 1e-6)).all()
    assert (model.variance([0.0, 20.0], [3.0]) > 100 * at_data.max(0)).all()
    np.testing.assert_allclose(model.variance([0.0, 1e4], [1e4]), prior, rtol=1e-9)


def test_save_and_load_give_the_same_model(tmp_path, model):
    path = model.save(tmp_path / "models" / "gp.parquet")
    loaded = api.load_model(path)
    x, u = _points(20, seed=5)
    np.testing.assert_array_equal(loaded.predict(x, u), model.predict(x, u))
    np.testing.assert_array_equal(loaded.variance(x, u), model.variance(x, u))
    for a, b in zip(loaded.affine(x, u), model.affine(x, u)):
        np.testing.assert_array_equal(a, b)
    assert loaded.record.meta == model.record.meta
    assert (loaded.state_names, loaded.angle_states, loaded.period) == (model.state_names, model.angle_states, PERIOD)


def test_fit_defaults_and_wrong_arrays():
    """Names default to x0…/u0…; every gp input and output; mismatched arrays are one-line errors."""
    x, u, x_next = rk4_transitions(12, PERIOD, np.random.default_rng(6), [-1.0, -1.0], [1.0, 1.0], [-0.5], [0.5])
    m = api.fit(x, u[:, 0], x_next, PERIOD, restarts=1, max_iter=20)
    assert m.state_names == ("x0", "x1") and m.input_names == ("u0",) and m.angle_states == ()
    assert m.record.meta["gp_inputs"] == ["x0", "x1", "u0"] and m.record.meta["hypers"]["periodic_dims"] == []
    bad_x = x.copy()
    bad_x[3, 1] = np.nan
    cases = [((bad_x, u, x_next), {}, "row 3"), ((x, u[:5], x_next), {}, "one row per transition"),
             ((x, u, x_next[:, :1]), {}, "x_next"), ((x, u, x_next), {"state_names": ["a"]}, "state_names"),
             ((x, u, x_next), {"angle_states": ["phi"]}, "angle_states")]
    for args, kwargs, match in cases:
        with pytest.raises(ValueError, match=match):
            api.fit(*args, PERIOD, **kwargs)
    with pytest.raises(ConfigError, match="gp_inputs"):
        api.fit(x, u, x_next, PERIOD, gp_inputs=["x0", "speed"])
    with pytest.raises(ConfigError, match="gp_outputs"):
        api.fit(x, u, x_next, PERIOD, gp_outputs=["x0"])


@pytest.mark.parametrize("system", ["pendulum", "segway_sim", "segway_hw"])
def test_mpc_files_give_the_stages_settings(system):
    """conf/mpc/<system>.yaml read by the API (its defaults list merged) = the composed config's."""
    from stages import factories

    with compose_config([f"system={system}"]) as cfg:
        expected = factories.mpc_settings(cfg)
        coords = factories.coordinates(cfg)
        target = list(cfg.system.closed_loop.target)
    assert api.mpc_settings(CONF_DIR / "mpc" / f"{system}.yaml", target, coords) == expected
    assert api.mpc_settings(system, target, coords) == expected  # a shipped tuning by name


def test_a_typo_in_the_mpc_settings_is_an_error(model):
    from omegaconf.errors import ConfigKeyError, MissingMandatoryValue, ValidationError

    good = api.read_mpc_yaml(CONF_DIR / "mpc" / "pendulum.yaml")
    cases = [({**good, "horizn": 30}, ConfigKeyError, "horizn"),
             ({**good, "qp_form": "condensd"}, ValidationError, "condensd"),
             ({**good, "qp": {**good["qp"], "eps_ab": 1e-6}}, ConfigKeyError, "eps_ab"),
             ({k: v for k, v in good.items() if k != "horizon"}, MissingMandatoryValue, "horizon"),
             ({**good, "Q": [1.0]}, ConfigError, "mpc.Q"),
             ("pendulm", ValueError, "pendulm")]
    for mpc, error, match in cases:
        with pytest.raises(error, match=match):
            api.Controller(model, mpc, TARGET)
    with pytest.raises(ValueError, match="target"):
        api.Controller(model, good, [0.0])


def test_controller_steps_equal_the_closed_loop_driver(tmp_path, model):
    """60 swing-up steps on the fine-RK4 plant: the API controller (one instance, run twice with a
    reset between) gives LTVMPC's inputs and plans as run_closed_loop drives it, to 1e-12."""
    from stages import factories

    path = model.save(tmp_path / "gp.parquet")
    steps = 60
    with compose_config(["system=pendulum"]) as cfg:
        reference = factories.make_controller(cfg, GPModel.read(path).dynamics())  # the evaluate stage's
    roll = run_closed_loop(AnalyticPlant(pendulum(), 1e-3), reference, X0, PERIOD, steps, task=HoldTask(TARGET))
    assert len(roll.u) == steps and set(roll.status) == {"solved"}

    ctrl = api.Controller.from_artifacts(path, CONF_DIR / "mpc" / "pendulum.yaml", TARGET)
    assert ctrl.settings.qp_form == "condensed"
    plant = AnalyticPlant(pendulum(), 1e-3)
    for _ in range(2):
        ctrl.reset()
        plant.reset(X0)
        x, us, preds = plant.state(), [], []
        for _ in range(steps):
            us.append(ctrl.step(x))
            preds.append(ctrl.last.x_pred_next)
            x = plant.step(us[-1], PERIOD)
        np.testing.assert_allclose(np.array(us), roll.u, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.array(preds), roll.x_pred_next, rtol=0, atol=1e-12)
    ctrl.set_target([0.1, 0.0])
    np.testing.assert_array_equal(ctrl.target, [0.1, 0.0])
    with pytest.raises(ValueError, match="target"):
        ctrl.set_target([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        ctrl.step([np.nan, 0.0])


def test_the_controller_takes_any_dynamics_model():
    from pipeline.dynamics import SystemDynamics

    ctrl = api.Controller(SystemDynamics(pendulum(), PERIOD, 5), "pendulum", TARGET, angle_indices=[0])
    u = ctrl.step(np.array([np.pi - 0.1, 0.0]))
    assert u.shape == (1,) and abs(u[0]) <= 0.6 and ctrl.last.status == "solved"


def test_conf_is_the_checkout_s_or_the_packaged_one(tmp_path):
    from pipeline import resources

    assert resources.conf_dir() == ROOT / "conf"
    checkout, site = tmp_path / "checkout", tmp_path / "site"
    for conf in (checkout / "conf", site / "pipeline" / "conf"):
        conf.mkdir(parents=True)
        (conf / "config.yaml").write_text("{}\n")
    (checkout / "pipeline").mkdir()
    assert resources.find_conf(checkout / "pipeline") == checkout / "conf"
    assert resources.find_conf(site / "pipeline") == site / "pipeline" / "conf"
    with pytest.raises(FileNotFoundError, match="config.yaml"):
        resources.find_conf(tmp_path / "elsewhere" / "pipeline")


def test_the_diffgp_script_lists_the_stages():
    """The console script of [project.scripts] (installed by ``make setup``) is the CLI."""
    from stages import STAGES

    script = shutil.which("diffgp", path=str(Path(sys.executable).parent))
    if script is None:
        pytest.skip("diffgp is not installed in this environment: run `make setup`")
    proc = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for stage in STAGES:
        assert f"\n  {stage} " in proc.stdout, stage


@pytest.mark.slow
def test_a_wheel_ships_conf_and_runs_outside_the_checkout(tmp_path):
    """Build a wheel from a copy of the sources, install it into a folder, run the CLI from
    elsewhere: Hydra finds the wheel's pipeline/conf."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("pipeline", "stages", "conf"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--quiet"]
    subprocess.run([*pip, "wheel", str(src), "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "wheel")],
                   check=True, timeout=300)
    wheel = next((tmp_path / "wheel").glob("diffgp-*.whl"))
    subprocess.run([*pip, "install", "--no-deps", "--target", str(tmp_path / "site"), str(wheel)], check=True,
                   timeout=300)
    shipped = tmp_path / "site" / "pipeline" / "conf"
    assert sorted(p.relative_to(shipped) for p in shipped.rglob("*.yaml")) == \
        sorted(p.relative_to(CONF_DIR) for p in CONF_DIR.rglob("*.yaml"))
    env = {"PYTHONPATH": str(tmp_path / "site"), "PATH": "/usr/bin:/bin", "PYTHONWARNINGS": "ignore"}
    where = subprocess.run([sys.executable, "-c", "import pipeline.resources as r; print(r.conf_dir())"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert where.stdout.strip() == str(shipped), where.stderr
    job = subprocess.run([sys.executable, "-m", "pipeline", "stage=fit", "system=pendulum", "--cfg", "job"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert job.returncode == 0, job.stderr
    assert "restarts: 5" in job.stdout and "name: pendulum" in job.stdout
