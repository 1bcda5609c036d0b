# iLQR MPC along the project's iLQR swing-up + LQR (baselines.md D.6). The LQR's weights are in lqr.yml.
common:
  N: 100                   # horizon knots (99 torques)
  dt: 0.002                # s, RK4; the stored 1 ms trajectory is resampled to this grid
  max_iter: 10             # iLQR iterations per control step (tracking phase)
  max_iter_final: 1        # ... in the final phase (after the reference ends); chosen on validation runs
                           # (python -m controllers.ilqr.validate_mpc): 1 gave the same successes and displaced
                           # swing-up scores there as 10 on both robots (and 2, 3 on the pendubot), ~35 % fewer
                           # iterations
  break_cost_redu: 1.0e-6  # stop when the expected cost reduction is below this
  regu_init: 1.0           # Levenberg-Marquardt mu on Q_uu, restarted every step
  min_regu: 0.01
  max_regu: 1.0e+4
  regu_up: 2.0             # mu <- 2 mu after a rejected step
  regu_down: 0.7           # mu <- 0.7 mu after an accepted step
  n_alphas: 8              # line search alpha = 1, 1/2, ..., 1/128
  goal: [3.141592653589793, 0.0, 0.0, 0.0]
  tracking: {sCu: 0.1, sCp: [0.1, 0.1], sCv: [0.01, 0.1], fCp: [100.0, 10.0], fCv: [10.0, 1.0]}
  final: {sCu: 0.1, sCp: [0.1, 0.1], sCv: [0.01, 0.01], fCp: [10.0, 10.0], fCv: [1.0, 1.0]}
pendubot:
  epsilon: [0.2, 0.2, 1.0, 1.0]     # switch to LQR when max_i(|wrap_top(x)_i - goal_i| - eps_i) <= 0
acrobot:
  epsilon: [0.14, 0.14, 0.5, 0.5]
types:                   # the type of every option (checked for --set KEY=VALUE)
  N: int
  dt: float
  max_iter: int
  max_iter_final: int
  break_cost_redu: float
  regu_init: float
  min_regu: float
  max_regu: float
  regu_up: float
  regu_down: float
  n_alphas: int
  goal: floats
  tracking: mapping
  final: mapping
  epsilon: floats
