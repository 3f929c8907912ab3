# Swing-up LTV-MPC at the swingup dataset's period (0.05 s): 30 knots = 1.5 s of look-ahead.
horizon: 30
Q: [1.0, 0.1]
R: [0.01]
Q_f: [100.0, 10.0]
u_lo: [-0.6]
u_hi: [0.6]
trust_u: 1.0               # |u_k - u_bar_k| <= 1, as in the authors' code
first_step_iterations: 10  # SQP iterations from the zero-input guess at t = 0
candidate: rollout
qp_form: condensed          # the fast path (DAQP on the condensed QP, exact); sparse: OSQP, the reference form
qp:
  eps_abs: 1.0e-6
  eps_rel: 1.0e-6
  max_iter: 20000
  polish: true
  polish_refine_iter: 10
  check_termination: 10
  adaptive_rho_interval: 25
