"""One (output, restart) fit by L-BFGS on the closed-form marginal likelihood
(``FitSettings(engine="closed_form")``, the stages' default).

The optimiser is the per-output reference's (:func:`pipeline.gp.fit._fit_restart`): torch's
L-BFGS algorithm, run on numpy (:mod:`pipeline.gp.lbfgs`), strong-Wolfe line search, the same
tolerances, history and iteration limit, from the same start, on the same raw parameters and
GPyTorch constraints. Only the objective differs in
how it is computed: :class:`pipeline.gp.mll_numpy.NegMLL`, one member of
:class:`pipeline.gp.fit_batched.BatchedNegMLL` in numpy and LAPACK (to 1e-15 of it),

.. math::

    L(θ) = \\frac{1}{2M}\\big(ỹᵀ K^{-1} ỹ + \\log|K| + M \\log 2π\\big),

with its gradient in closed form (equal to GPyTorch's ExactMarginalLogLikelihood through autograd
to 1e-15 in the loss and 1e-13 in the gradient, ``tests/test_gp_batched.py``) instead of
GPyTorch's model, lazy tensors and backward pass (about 7x faster an evaluation at a dozen
points, 2.3x at 180). The path therefore differs from the reference
only by rounding; where the likelihood is flat enough that rounding picks the end point (a
constant-mean GP on a dozen noise-free points, lengthscales at hundreds of spreads), the two can
stop at different points of the ridge (``tests/test_gp_closed_form.py`` measures both cases).

Up to GPyTorch's ``max_cholesky_size`` (800 points) the reference uses a Cholesky factor too;
above it GPyTorch switches to conjugate gradients and stochastic log-determinants, while this
objective stays exact (and its (M, M, d) differences cost 16 M² d bytes: about 1 GB at M = 3000,
d = 7).

A loss that is not finite (K not positive definite after GPyTorch's jitter schedule) stops the
run, as GPyTorch's NotPSDError does in the reference; the best finite iterate is kept.
"""

from __future__ import annotations

import torch

from pipeline.gp.fit import lbfgs_best_iterate
from pipeline.gp.fit_batched import fitted_members, initial_theta, objective_for
from pipeline.gp.mll_numpy import NegMLL


def fit_restart_closed_form(x: torch.Tensor, y: torch.Tensor, periodic_dims, rbf_dims, settings, start,
                            band, affine_kernel) -> tuple[dict, float] | None:
    """One L-BFGS run from ``start`` = (λ, ℓ): (hyperparameters, loss) at its best finite iterate,
    or None (no finite evaluation, or the affine weights' K not positive definite)."""
    objective = objective_for(x, y[None], periodic_dims, rbf_dims, settings, band, affine_kernel)
    numpy_objective = NegMLL(objective)

    # out of the positive-definite region: the best iterate so far
    theta, loss = lbfgs_best_iterate(initial_theta(objective, [start], settings, band)[0].numpy(), numpy_objective,
                                     settings.max_iter)
    if theta is None:
        return None
    (result,) = fitted_members(objective, torch.as_tensor(theta)[None], torch.tensor([loss], dtype=torch.float64),
                               periodic_dims, rbf_dims, settings, affine_kernel, x)
    return result
