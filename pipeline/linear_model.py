"""The affine least-squares baseline the GP is measured against: Δx ≈ W s + b per learned output.

Fitted on the same (s, y) as the GP (``stages/fit.py``: s = [x; u][input_index], y = Δx of the
learned states), by ridge least squares on standardised inputs, and returned in the original
units, so the model is a plain affine map of s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class AffineFit:
    """m(s) = W s + b: W (n_out, d), b (n_out,), in the units of s and y."""

    W: np.ndarray
    b: np.ndarray

    def __post_init__(self):
        W, b = np.asarray(self.W, dtype=np.float64), np.asarray(self.b, dtype=np.float64)
        if W.ndim != 2 or b.shape != (W.shape[0],):
            raise ValueError(f"AffineFit needs W (n_out, d) and b (n_out,), got W {W.shape}, b {b.shape}")
        object.__setattr__(self, "W", W)
        object.__setattr__(self, "b", b)

    @property
    def n_out(self) -> int:
        return self.W.shape[0]

    @property
    def d(self) -> int:
        return self.W.shape[1]

    def mean(self, s: np.ndarray) -> np.ndarray:
        """m (Q, n_out) at inputs s (Q, d)."""
        return np.atleast_2d(s) @ self.W.T + self.b

    def mean_and_jacobian(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """m (Q, n_out) and ∂m/∂s = W for every row (Q, n_out, d)."""
        s = np.atleast_2d(s)
        return self.mean(s), np.broadcast_to(self.W, (s.shape[0],) + self.W.shape)

    def to_dict(self) -> dict:
        """Plain lists, for an artifact's meta."""
        return {"W": self.W.tolist(), "b": self.b.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> AffineFit:
        return cls(np.array(d["W"], dtype=np.float64).reshape(len(d["b"]), -1), np.array(d["b"], dtype=np.float64))


def fit_affine(s: np.ndarray, y: np.ndarray, ridge: float) -> AffineFit:
    """Ridge least squares of y (n, n_out) on s (n, d) with an unpenalised intercept.

    With μ_j, σ_j the mean and (population) standard deviation of input j and
    z_ij = (s_ij − μ_j) / σ_j (z_ij := 0, σ_j := 1 where input j is constant), each output o solves

    .. math::

        \\min_{v_o, c_o} \\; \\frac1n \\sum_i (y_{io} − v_o · z_i − c_o)^2 + λ ‖v_o‖^2,

    i.e. in the original units, with W_oj = v_oj / σ_j and b_o = c_o − W_o · μ,

    .. math::

        \\min_{W, b} \\; \\frac1n \\sum_i ‖y_i − W s_i − b‖^2 + λ \\sum_{o,j} σ_j^2 W_{oj}^2 .

    As z is centred, c_o = ȳ_o exactly and v_o = (ZᵀZ/n + λ I)⁻¹ Zᵀ(y_o − ȳ_o)/n, where ZᵀZ/n is
    the inputs' correlation matrix (unit diagonal). So λ (``ridge`` ≥ 0, dimensionless) is the
    fraction of each input's variance added to the diagonal: independent of the units of s and y
    and of the number of points. λ = 0 is plain least squares (minimum-norm v where Z is rank
    deficient; a constant input gets W_oj = 0). Solved by ``np.linalg.lstsq`` on the stacked
    system [Z; √(nλ) I] v = [y − ȳ; 0], not through the normal equations.
    """
    s, y = np.asarray(s, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if s.ndim != 2 or y.ndim != 2 or s.shape[0] != y.shape[0] or s.shape[0] == 0:
        raise ValueError(f"fit_affine needs s (n, d) and y (n, n_out) with n ≥ 1, got {s.shape} and {y.shape}")
    if not (np.isfinite(s).all() and np.isfinite(y).all()):
        raise ValueError("fit_affine: s and y must be finite")
    if not (np.isfinite(ridge) and ridge >= 0):
        raise ValueError(f"fit_affine: ridge must be finite and ≥ 0, got {ridge}")
    n, d = s.shape
    constant = np.ptp(s, axis=0) == 0  # exactly: s.std of a constant column may round to ~1e-17
    mu, sigma = s.mean(0), np.where(constant, 1.0, s.std(0))
    z = np.where(constant, 0.0, (s - mu) / sigma)
    y_mean = y.mean(0)
    lhs = np.vstack([z, np.sqrt(n * ridge) * np.eye(d)])
    rhs = np.vstack([y - y_mean, np.zeros((d, y.shape[1]))])
    v = np.linalg.lstsq(lhs, rhs, rcond=None)[0].T  # (n_out, d)
    W = v / sigma
    return AffineFit(W, y_mean - W @ mu)
