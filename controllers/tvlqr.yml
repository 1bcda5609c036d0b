# TVLQR along the project's iLQR swing-up trajectory + LQR (baselines.md D.4).
# The LQR stabiliser's weights are in lqr.yml.
common:
  goal: [3.141592653589793, 0.0, 0.0, 0.0]
  num_break: 40                      # pieces of the piecewise-cubic fits of x, u and K
  Q: [0.64, 0.56, 0.13, 0.037]
  R: [0.82, 0.82]
pendubot:
  Qf: lqr                            # the LQR stabiliser's S
  epsilon: [0.05, 0.05, 0.1, 0.1]    # switch to LQR when max_i(|wrap_top(x)_i - goal_i| - eps_i) <= 0
acrobot:
  Qf: [64.0, 56.0, 13.0, 3.7]
  epsilon: [0.1, 0.1, 0.5, 0.5]
types:                             # the type of every option (checked for --set KEY=VALUE)
  goal: floats
  num_break: int
  Q: floats
  R: floats
  Qf: floats|lqr
  epsilon: floats
