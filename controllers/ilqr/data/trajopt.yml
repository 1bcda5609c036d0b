# Settings of the stored iLQR swing-ups (python -m controllers.ilqr --robot ROBOT); baselines.md D.3.
# Weights are the reference's; the stage weights are divided by N - 1 in trajopt.optimize.
common:
  N: 6000                 # knots (N - 1 = 5999 torques), 6 s
  dt: 0.001               # s, RK4
  x0: [0.0, 0.0, 0.0, 0.0]
  goal: [3.141592653589793, 0.0, 0.0, 0.0]
  torque_limit: 5.0       # Nm during optimisation (controllers clip at 6 Nm, leaving margin for feedback)
  seed: 0                 # initial torques uniform in [0, init_scale) from numpy default_rng(seed)
  init_scale: 1.0e-4
  max_iter: 10000         # cap (both robots converge well before; ~5 ms per iteration)
  tol: 1.0e-6             # stop when the expected cost reduction is below this
  mu0: 1.0e-2             # Levenberg-Marquardt regularisation of Q_uu
  mu_min: 1.0e-6
  mu_max: 1.0e+6
  mu_up: 4.0
  mu_down: 0.5
  n_alphas: 12            # line search alpha = 1, 1/2, ..., 2^-11
pendubot:
  sCu: 1.0
  sCp: [0.1, 0.2]
  sCv: [0.0, 0.0]
  fCp: [10.0, 20.0]
  fCv: [10.0, 20.0]
acrobot:
  sCu: 99.7938814
  sCp: [20.6969312, 76.9967729]
  sCv: [0.155726136, 5.42226523]
  fCp: [382.623819, 7053.1559]
  fCv: [58.9790058, 90.14595]
