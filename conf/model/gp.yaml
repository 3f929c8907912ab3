# One exact GP per output: ScaleKernel(Periodic(angles) x RBF-ARD(rest)), fit by L-BFGS.
restarts: 5
max_iter: 200
noise_floor: 1.0e-8   # on standardised targets (variance)
noise_init: 1.0e-4
periodic_period: 6.283185307179586
threads: 1
workers: 2            # forked processes for the independent (output, restart) fits; same result for any count
engine: closed_form   # closed_form: L-BFGS (torch's, on numpy) on the closed-form likelihood | gpytorch: the same on GPyTorch's model (reference) | batched: one vectorised BFGS
affine_ridge: 1.0e-6  # the affine least-squares baseline fitted beside each GP (fraction of each input's variance)
mean: constant        # prior mean per output: constant (the targets' mean) | affine (w's + c; angles by sin, cos; weights integrated out) | least_squares (the affine baseline, fixed; an angle the data wrap by sin, cos)
mean_prior_std: 10.0  # b: the affine mean's weights ~ N(0, b^2 I) on standardised features and targets (pendulum n = 4..12: 10 and 100 alike, 1 worse)
residual_mean: affine # prior mean of the nominal model's residual GP (system.residual_gp: closed-loop model gp_residual)
affine_mean_gp: true  # also fit the affine-mean GP (bounded lengthscales) beside each GP: closed-loop model gp_affine
gp_affine_mean: affine  # its prior mean: affine (weights integrated out) | least_squares (the affine baseline's line, fixed, wrapped angles by sin, cos; the kernel fitted on its residuals)
gp_select: true       # also write gp_select: gp or gp_affine, the lower one-step error on the collected rows the clustering left out
select_min_left_out: 20      # fewer left-out rows: gp_select by the leave-one-out error on the training rows (select_loo)
select_loo: true             # false: with fewer left-out rows, gp_select is select_fallback
select_fallback: gp_affine   # gp | gp_affine (also when no score is finite)
sparse_hypers: bound  # a dataset's sparse GP (its sparse_gp): subset (the GP's fit on the inducing points) | bound (L-BFGS on the collapsed bound from there)
sparse_max_iter: 50   # L-BFGS iterations on the bound, per output
sparse_exact_check: 500  # training inputs where the sparse GP's mean and Jacobian are compared with the exact GP's (0: not)
lengthscale_bounds:   # per mean: [lo, hi] x each input's training std (periodic: p sqrt(lambda)/2pi); null: unbounded
  constant: null      # off: the constant-mean fits stay bit-identical
  affine: [0.1, .inf]
  least_squares: [0.1, 1.0]  # the kernel corrects a fixed line near the data (longer lengthscales carried the correction past it: README)
lengthscale_prior:    # per mean: [median x each input's training std, ln-std] of a log-normal prior on every lengthscale (a MAP fit); null: ML-II
  constant: null      # off: the paper's fits (measured [30, 1.5]: fewer points for the goal task, a smaller push margin; README)
  affine: null        # measured [30, 1.5]: the affine-mean GP's first push margin (7/10 at 40 N s); README
  least_squares: null
