# The lab's baseline MPC for this segway (shared/reference/segway.md): N = 40 at 0.05 s,
# weights on [X, Y, theta, v, theta_dot, psi, psi_dot], psi relative to psi_eq.
horizon: 40
Q: [10.0, 10.0, 0.0, 0.0, 10.0, 1.0, 10.0]
R: [0.1, 0.1]
Q_f: [1000.0, 1000.0, 0.0, 1.0, 100.0, 100.0, 200.0]
u_lo: [-6.0, -6.0]
u_hi: [6.0, 6.0]
trust_u: null
first_step_iterations: 3
candidate: shifted            # the shifted optimum: the segway needs no re-simulation (and it is 3x faster)
qp_form: condensed           # the fast path: DAQP on the condensed QP, exact (OSQP on the sparse form stops at its iteration limit on some N = 40 steps)
qp:
  eps_abs: 1.0e-6
  eps_rel: 1.0e-6
  max_iter: 20000
  polish: true
  polish_refine_iter: 10
  check_termination: 10
  adaptive_rho_interval: 25
tightened:                   # the uncertainty-aware GP-MPC (gp_tight): a soft pitch envelope |psi - psi_eq| <= 0.3 rad
  sigmas: 2.0                # tightened by 2 sigma_k of the GP's uncertainty propagated along each plan
  feedback: true             # through the plan closed by its LQR gains (open loop, sigma_N reaches 0.5 rad)
  x_lo: [-.inf, -.inf, -.inf, -.inf, -.inf, -0.161675576385, -.inf]
  x_hi: [.inf, .inf, .inf, .inf, .inf, 0.438324423615, .inf]
  bound_weight: 1000.0       # cost per rad^2 of violation (the QP stays feasible after a push)
