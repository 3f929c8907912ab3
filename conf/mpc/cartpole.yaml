# Cart-pole swing-up LTV-MPC (shared/reference/cartpole.md) at 0.05 s: weights on [p, p_dot, theta, theta_dot],
# theta's error taken wrapped (the nearest upright).
horizon: 20                  # 1 s of look-ahead: N = 25, 30 did worse with the GP; N = 40 solves exactly too (cond(P) ~ 1e12: the QR-factored form, pipeline/mpc/condensed.py)
Q: [5.0, 0.1, 10.0, 0.1]     # p weight 5 keeps |p| < 2 m without state bounds (hard bounds with the trust region made QPs infeasible)
R: [0.01]
Q_f: [5.0, 0.1, 10.0, 0.1]
u_lo: [-10.0]
u_hi: [10.0]
trust_u: 3.0                 # |u_k - u_bar_k| <= 3 N around the candidate
first_step_iterations: 10    # SQP iterations from the zero-input guess at t = 0
candidate: shifted           # the shifted previous plan: a re-simulated candidate of the unstable upright diverges
qp_form: condensed
qp:
  eps_abs: 1.0e-6
  eps_rel: 1.0e-6
  max_iter: 20000
  polish: true
  polish_refine_iter: 10
  check_termination: 10
  adaptive_rho_interval: 25
