# iLQR Riccati gains along the project's iLQR swing-up trajectory + LQR (baselines.md D.5).
# The LQR stabiliser's weights are in lqr.yml.
common:
  goal: [3.141592653589793, 0.0, 0.0, 0.0]
  epsilon: [0.05, 0.05, 0.1, 0.1]    # switch to LQR when max_i(|wrap_top(x)_i - goal_i| - eps_i) <= 0
pendubot: {}
acrobot: {}
types:                             # the type of every option (checked for --set KEY=VALUE)
  goal: floats
  epsilon: floats
