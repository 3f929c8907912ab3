"""The dynamics-model contract: what every model the LTV-MPC can run must satisfy.

In the style of GPyTorch's ``gpytorch/test/base_kernel_test_case.py``: :class:`DynamicsContract`
is a mixin holding the checks; a concrete ``Test…`` class (tests/test_dynamics_contract.py) only
says how to build its model and at which points to look at it, and inherits every check. The
model is anything :class:`pipeline.dynamics.DynamicsModel` describes — ``nx``, ``nu``,
``period``, ``predict(x, u) -> x⁺`` and ``affine(x̄, ū) -> (A, B, C)`` on batches of points —
as ``stages/factories.dynamics_for`` hands it to the controller.

The contract:

1. shapes: x⁺ (Q, nx), A (Q, nx, nx), B (Q, nx, nu), C (Q, nx), all finite float64; one point
   (nx,), (nu,) gives what a batch of one gives;
2. batching: a batch equals each of its points evaluated alone (to the model's round-off);
3. the affine model is the map's: A x̄ + B ū + C = x⁺(x̄, ū) at the operating point, and A, B
   are its Jacobians (central differences, ``conftest.central_jacobian``);
4. save / load: a model with a record (:class:`pipeline.records.GPModel`,
   :class:`pipeline.records.AffineModel`) written and read back predicts and linearises bit for
   bit as before;
5. determinism: two builds from the same data and seed predict and linearise bit for bit alike;
6. angles: on the states the controller treats as angles (the system's ``angle_states``, which
   ``make_controller`` passes to LTVMPC), θ + 2π gives the increment x⁺ − x and A, B of θ.
   A variant that is not periodic by construction (the affine least-squares baseline, linear in
   θ) says so with ``periodic_in_angles = False``; the check then asserts the shift does move
   it, so the declaration cannot go stale.

A concrete class sets ``coordinates`` (the system's :class:`pipeline.systems.base.Coordinates`)
and implements :meth:`create_model` (a fresh build each call) and :meth:`operating_points`; a
variant with a saved form implements :meth:`create_record` instead (the model is then the
record's ``dynamics()``, :meth:`dynamics_of`) and, if it is read some other way than its record
class's ``read``, :meth:`save_and_load`. Tolerances are class attributes, each justified where it is set.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import central_jacobian

from pipeline.systems.base import Coordinates


def _rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """M v per row: (Q, n, m) @ (Q, m) -> (Q, n)."""
    return np.einsum("qij,qj->qi", a, b)


def _scale(*arrays: np.ndarray) -> float:
    """max(1, max |entries|): the magnitude a relative tolerance is taken of."""
    return max(1.0, *(float(np.abs(a).max()) for a in arrays))


class DynamicsContract:
    """Mixin: every dynamics model the controller can run passes these checks.

    Not collected by itself (its name does not start with ``Test``); a concrete subclass named
    ``Test…`` is.
    """

    coordinates: Coordinates  # the system's names; its angle_indices are the controller's angles
    periodic_in_angles = True  # False: not 2π-periodic by construction (check 6 asserts it is not)

    # Round-off allowed between evaluations that are the same in exact arithmetic (a batch and
    # its points alone, θ and θ + 2π), relative to the size of what is compared and computed from
    # (max(1, |x̄|, |x⁺|, |A x̄|, …): see each check). 1e-12: ~5000 ulps, for models whose
    # evaluation has no cancellation (measured: ≤ 2e-17 for the analytic and least-squares
    # models' batches, ≤ 1.3e-15 for θ + 2π). The GP variants set their own.
    round_off_rtol = 1e-12
    # Central differences of predict() against A, B: step fd_eps on every coordinate of x and u,
    # error bound fd_atol · max(1, |A|, |B|). With eps = 1e-3 the truncation error is
    # eps²/6 · |∂³x⁺| ~ 1e-7 on these models and the round-off is (round-off of x⁺)/eps; measured
    # worst 4.1e-6 (the pendulum GP at noise floor 1e-8, whose predict() carries ~1e-9), 1.4e-6
    # (segway GP), 4.1e-7 (analytic segway), 3.6e-9 (least squares with kinematics). 3e-5 is 7x
    # above the worst, and ~20x below the smallest Jacobian bug seen here (a wrong midpoint factor
    # in the planar X, Y rows: 6e-4, tests/test_segway.py); a missing σ_y or 2π/p factor is O(0.1).
    fd_eps = 1e-3
    fd_atol = 3e-5
    # A x̄ + B ū + C against x⁺: C = x⁺ − A x̄ − B ū in floating point, so they agree to the
    # rounding of those two products and sums: a few ulps of max(1, |x̄|, |A x̄|, |C|). 1e-13
    # relative is ~500 ulps (measured ≤ 9e-16).
    affine_rtol = 1e-13

    # --- what a concrete class says ------------------------------------------------------------
    def create_record(self):
        """The variant's saved form (a record with ``write``, ``read`` and ``dynamics()``), freshly
        built from its data and seed; None (the default): the variant has no saved form."""
        return None

    def dynamics_of(self, record):
        """The model a record gives the controller (default: its ``dynamics()``)."""
        return record.dynamics()

    def create_model(self):
        """The dynamics model, freshly built from its data and seed (default: that of a fresh
        :meth:`create_record`)."""
        record = self.create_record()
        if record is None:
            raise NotImplementedError(f"{type(self).__name__}: implement create_model or create_record")
        return self.dynamics_of(record)

    def operating_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(x̄ (Q, nx), ū (Q, nu)) with Q ≥ 2, inside the model's data."""
        raise NotImplementedError

    def save_and_load(self, record, path: Path):
        """Write ``record`` to ``path`` and read the model back as the controller's artifacts are
        read (default: the record class's ``read`` with this system's names, as
        ``stages/factories.dynamics_for`` reads them, then :meth:`dynamics_of`)."""
        record.write(path, config={"test": "dynamics contract"})
        return self.dynamics_of(type(record).read(path, self.coordinates, "the contract's system"))

    # --- fixtures: one build per class ---------------------------------------------------------
    @pytest.fixture(scope="class")
    @classmethod
    def record(cls):
        return cls().create_record()

    @pytest.fixture(scope="class")
    @classmethod
    def model(cls, record):
        return cls().dynamics_of(record) if record is not None else cls().create_model()

    @pytest.fixture(scope="class")
    @classmethod
    def points(cls, model):
        x, u = (np.asarray(a, dtype=np.float64) for a in cls().operating_points())
        assert x.ndim == 2 and x.shape[1] == model.nx and u.shape == (len(x), model.nu) and len(x) >= 2
        return x, u

    # --- 1. shapes -----------------------------------------------------------------------------
    def test_shapes(self, model, points):
        x, u = points
        Q, nx, nu = len(x), self.coordinates.nx, self.coordinates.nu
        assert (model.nx, model.nu) == (nx, nu) and model.period > 0
        x_next = model.predict(x, u)
        A, B, C = model.affine(x, u)
        for name, a, shape in (("x⁺", x_next, (Q, nx)), ("A", A, (Q, nx, nx)), ("B", B, (Q, nx, nu)),
                               ("C", C, (Q, nx))):
            assert a.shape == shape, f"{name}: shape {a.shape}, expected {shape}"
            assert a.dtype == np.float64 and np.isfinite(a).all(), name

    def test_single_point_is_a_batch_of_one(self, model, points):
        x, u = points
        np.testing.assert_array_equal(np.reshape(model.predict(x[0], u[0]), (1, -1)), model.predict(x[:1], u[:1]))
        for one, batch, name in zip(model.affine(x[0], u[0]), model.affine(x[:1], u[:1]), "ABC"):
            np.testing.assert_array_equal(np.reshape(one, batch.shape), batch, err_msg=name)

    # --- 2. batching ---------------------------------------------------------------------------
    def test_batch_equals_points_alone(self, model, points):
        x, u = points
        x_next = model.predict(x, u)
        A, B, C = model.affine(x, u)
        alone = [(model.predict(x[i:i + 1], u[i:i + 1]), *model.affine(x[i:i + 1], u[i:i + 1])) for i in range(len(x))]
        # relative to everything the outputs are computed from (C = x⁺ − A x̄ − B ū rounds like A x̄)
        tol = self.round_off_rtol * _scale(x, x_next, A, B, _rows(A, x))
        for k, (name, batch) in enumerate((("x⁺", x_next), ("A", A), ("B", B), ("C", C))):
            each = np.concatenate([a[k] for a in alone])
            np.testing.assert_allclose(each, batch, rtol=0, atol=tol, err_msg=name)

    # --- 3. the affine model is the map's ------------------------------------------------------
    def test_affine_reproduces_prediction_at_operating_point(self, model, points):
        x, u = points
        A, B, C = model.affine(x, u)
        x_next = model.predict(x, u)
        Ax, Bu = _rows(A, x), _rows(B, u)
        np.testing.assert_allclose(Ax + Bu + C, x_next, rtol=0, atol=self.affine_rtol * _scale(x, Ax, Bu, C))

    def test_jacobians_match_central_differences(self, model, points):
        x, u = points
        A, B, _ = model.affine(x, u)
        A_fd = central_jacobian(lambda xx: model.predict(xx, u), x, self.fd_eps)
        B_fd = central_jacobian(lambda uu: model.predict(x, uu), u, self.fd_eps)
        tol = self.fd_atol * _scale(A, B)
        np.testing.assert_allclose(A, A_fd, rtol=0, atol=tol, err_msg="A")
        np.testing.assert_allclose(B, B_fd, rtol=0, atol=tol, err_msg="B")

    # --- 4. save / load ------------------------------------------------------------------------
    def test_save_load_round_trip_is_exact(self, record, model, points, tmp_path):
        if record is None:
            pytest.skip(f"{type(self).__name__}: no saved form (built from the system's parameters)")
        x, u = points
        loaded = self.save_and_load(record, tmp_path / "model.parquet")
        assert (loaded.nx, loaded.nu, loaded.period) == (model.nx, model.nu, model.period)
        np.testing.assert_array_equal(loaded.predict(x, u), model.predict(x, u))
        for a, b, name in zip(loaded.affine(x, u), model.affine(x, u), "ABC"):
            np.testing.assert_array_equal(a, b, err_msg=name)

    # --- 5. determinism ------------------------------------------------------------------------
    def test_rebuild_is_identical(self, model, points):
        x, u = points
        again = self.create_model()
        assert again is not model
        np.testing.assert_array_equal(again.predict(x, u), model.predict(x, u))
        for a, b, name in zip(again.affine(x, u), model.affine(x, u), "ABC"):
            np.testing.assert_array_equal(a, b, err_msg=name)

    # --- 6. angles -----------------------------------------------------------------------------
    def test_angle_turn_leaves_increment_unchanged(self, model, points):
        angles = self.coordinates.angle_indices
        if not angles:
            pytest.skip(f"{type(self).__name__}: no angle states")
        x, u = points
        h = model.predict(x, u) - x
        A, B, _ = model.affine(x, u)
        for i in angles:
            for turn in (2 * math.pi, -2 * math.pi):
                xs = x.copy()
                xs[:, i] += turn
                hs = model.predict(xs, u) - xs
                As, Bs, _ = model.affine(xs, u)
                if not self.periodic_in_angles:
                    # declared non-periodic: the turn must really move the increment
                    assert np.abs(hs - h).max() > 1e3 * self.round_off_rtol * _scale(x, h), \
                        f"{type(self).__name__} is 2π-periodic in state {i}: drop periodic_in_angles = False"
                    continue
                # x⁺ − x subtracts |θ| + 2π ≈ 10 from x⁺: the increment carries that rounding too
                tol = self.round_off_rtol * _scale(xs, h)
                np.testing.assert_allclose(hs, h, rtol=0, atol=tol, err_msg=f"increment, state {i} {turn:+.3f}")
                np.testing.assert_allclose(As, A, rtol=0, atol=self.round_off_rtol * _scale(A),
                                           err_msg=f"A, state {i} {turn:+.3f}")
                np.testing.assert_allclose(Bs, B, rtol=0, atol=self.round_off_rtol * _scale(B),
                                           err_msg=f"B, state {i} {turn:+.3f}")
