"""Every dynamics model the controller can run (stages/factories.dynamics_for) passes the contract
of tests/dynamics_contract.py: each class below only says how its model is built.

Variants: the paper's GP (constant prior mean, closed-loop name ``gp``), the affine-mean GP
(``gp_affine``), the affine least-squares baseline (``affine``), the analytic model
(``true`` / ``nominal``) and, on the segway, the nominal model plus a GP of its residual
(``gp_residual``), on the pendulum (nx = 2, nu = 1: the swing-up dataset's layout,
s = [θ, θ̇, u]) and on the segway (nx = 7, nu = 2: X, Y left out of the model's inputs and
outputs and propagated by the planar midpoint kinematics). Models are built as the fit stage
builds them (``pipeline.gp.training.fit_record``, the stage's affine record), on few points with
one short restart so the suite stays quick.
"""

from __future__ import annotations

import numpy as np

from conftest import fit_settings, pendulum, rk4_transitions, segway, segway_params
from dynamics_contract import DynamicsContract

from pipeline import api
from pipeline.config import GPMean, ModelConfig, lengthscale_bounds
from pipeline.dynamics import SystemDynamics
from pipeline.gp.layout import input_index, output_layout
from pipeline.gp.training import fit_record
from pipeline.linear_model import fit_affine
from pipeline.records import AffineModel
from pipeline.systems import Segway

T = 0.05  # s, the control period of both systems' closed loops
SUBSTEPS = 5  # the analytic model's RK4 substeps per period (closed_loop.true_model_substeps)
MODEL = ModelConfig()  # the fit stage's defaults (conf/model/gp.yaml): noise floor, bands, ridge


# --- systems: coordinates, data, operating points ---------------------------------------------
class _Pendulum:
    coordinates = pendulum().coordinates
    gp_inputs, gp_outputs = ["theta", "theta_dot", "u"], None

    def data(self):
        """34 swing-up transitions (paper Fig. 3's count) of the RK4 pendulum at T."""
        return rk4_transitions(34, T, np.random.default_rng(0), [-np.pi, -5.0], [np.pi, 5.0], [-0.6], [0.6])

    def operating_points(self):
        rng = np.random.default_rng(1)
        return rng.uniform([-3.0, -4.0], [3.0, 4.0], (6, 2)), rng.uniform(-0.5, 0.5, (6, 1))

    def analytic(self):
        return pendulum()


class _Segway:
    coordinates = segway().coordinates
    gp_inputs = ["theta", "v", "theta_dot", "psi", "psi_dot", "u_left", "u_right"]
    gp_outputs = ["theta", "v", "theta_dot", "psi", "psi_dot"]  # X, Y: midpoint kinematics
    EQ = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1383, 0.0])  # upright: ψ_eq = 0.1383 rad
    SPREAD = np.array([1.0, 1.0, np.pi, 0.5, 0.5, 0.1, 0.5])

    def _states(self, rng, n):
        return self.EQ + rng.uniform(-self.SPREAD, self.SPREAD, (n, 7)), rng.uniform(-2.0, 2.0, (n, 2))

    def data(self):
        """40 transitions of the analytic segway at T around the upright, headings all round."""
        x, u = self._states(np.random.default_rng(0), 40)
        return x, u, SystemDynamics(segway(), T, SUBSTEPS).predict(x, u)

    def operating_points(self):
        return self._states(np.random.default_rng(1), 6)

    def analytic(self):
        return segway()


# --- models: how each variant is built -----------------------------------------------------------
class _GP:
    """A GP fitted as stage=fit fits it (one restart of ≤ 100 L-BFGS iterations, seed 0)."""

    mean = GPMean.constant
    # The posterior mean is Σ_m α_m k(s, s_m) with |α| large at the paper's noise floor (1e-8):
    # those terms cancel to the prediction, so the order of the sums (one query row or many: a
    # different BLAS kernel) moves it by up to ~1e-9 of max(1, |x̄|, |x⁺|). Measured at these
    # operating points: 2.8e-10 (pendulum, both means), 1.6e-10 (segway); up to 1.0e-9 at other
    # pendulum points; tests/test_segway.py sees 7.9e-9 between two evaluators of one segway fit.
    # 2e-8 allows 20x the worst; pairing a query with another row's input moves x⁺ by O(0.1).
    # (θ + 2π moves these GPs by ≤ 7e-16: the periodic features cos a, sin a absorb the turn.)
    round_off_rtol = 2e-8

    def create_record(self):
        settings = fit_settings(restarts=1, max_iter=100, noise_floor=MODEL.noise_floor, noise_init=MODEL.noise_init,
                                period=MODEL.periodic_period, mean=self.mean.value,
                                lengthscale_bounds=lengthscale_bounds(MODEL, self.mean))
        return fit_record(*self.data(), self.coordinates, self.gp_inputs, self.gp_outputs, T, settings, "contract")


class _LeastSquares:
    """The fit stage's affine baseline: ridge least squares on the GP's (s, y) and layout."""

    periodic_in_angles = False  # Δx = W s + b is linear in θ: not 2π-periodic by construction

    def create_record(self):
        x, u, x_next = self.data()
        index = input_index(self.coordinates, self.gp_inputs)
        outputs, kinematics = output_layout(self.coordinates, self.gp_outputs)
        s, y = np.concatenate([x, u], axis=1)[:, index], (x_next - x)[:, outputs]
        c = self.coordinates
        layout = {"gp_inputs": self.gp_inputs, "input_index": index, "output_index": outputs,
                  "kinematics": kinematics, "state_names": list(c.state_names), "input_names": list(c.input_names),
                  "angle_states": list(c.angle_states), "period": T, "dataset": "contract"}
        fit = fit_affine(s, y, MODEL.affine_ridge)
        return AffineModel(s, y, {**layout, "fit": fit.to_dict(), "ridge": MODEL.affine_ridge})


class _ResidualGP(_GP):
    """The nominal segway plus a GP of its residual (``gp_residual``, fitted as stage=fit fits it
    with ``system.residual_gp``), on transitions of a segway whose body is 20 % heavier and whose
    motor constant is 10 % lower than the nominal model's: a mismatch the GP must learn. Its prior
    mean is the fit stage's default ``model.residual_mean``."""

    mean = MODEL.residual_mean

    def data(self):
        x, u = self._states(np.random.default_rng(0), 40)
        plant = Segway(**{**segway_params(), "m_b": 1.2 * segway_params()["m_b"], "K": 0.9 * segway_params()["K"]})
        return x, u, SystemDynamics(plant, T, SUBSTEPS).predict(x, u)

    def create_record(self):
        settings = fit_settings(restarts=1, max_iter=100, noise_floor=MODEL.noise_floor, noise_init=MODEL.noise_init,
                                period=MODEL.periodic_period, mean=self.mean.value,
                                lengthscale_bounds=lengthscale_bounds(MODEL, self.mean))
        residual_of = {"model": "pipeline.systems.segway.Segway", "params": segway_params(), "substeps": SUBSTEPS}
        return fit_record(*self.data(), self.coordinates, self.gp_inputs, self.gp_outputs, T, settings, "contract",
                          residual_of)


class _Analytic:
    """The true / nominal model (stages/factories.analytic_dynamics): no saved form."""

    def create_model(self):
        return SystemDynamics(self.analytic(), T, SUBSTEPS)


# --- the variants ---------------------------------------------------------------------------------
class TestPendulumGP(_GP, _Pendulum, DynamicsContract):
    def save_and_load(self, record, path):
        """Through the Python API: LearnedModel.save, load_model (the record the stage writes)."""
        api.LearnedModel(record).save(path)
        return api.load_model(path).dynamics


class TestPendulumAffineMeanGP(_GP, _Pendulum, DynamicsContract):
    mean = GPMean.affine


class TestPendulumLeastSquares(_LeastSquares, _Pendulum, DynamicsContract):
    pass


class TestPendulumAnalytic(_Analytic, _Pendulum, DynamicsContract):
    pass


class TestSegwayGP(_GP, _Segway, DynamicsContract):
    pass


class TestSegwayLeastSquares(_LeastSquares, _Segway, DynamicsContract):
    pass


class TestSegwayAnalytic(_Analytic, _Segway, DynamicsContract):
    pass


class TestSegwayResidualGP(_ResidualGP, _Segway, DynamicsContract):
    pass
