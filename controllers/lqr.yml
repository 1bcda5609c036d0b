# LQR stabiliser about the upright (baselines.md D.2). Q, R: diagonals (or full matrices); u = -K (y - goal).
common:
  Q: [0.97, 0.93, 0.39, 0.26]
  R: [0.11, 0.11]
  goal: [3.141592653589793, 0.0, 0.0, 0.0]
  cost_to_go_cut: 1000.0     # above this (y-g)^T S (y-g) the controller outputs failure_value
  failure_value: 0.0         # Nm
pendubot: {}
acrobot: {}
types:                       # the type of every option (checked for --set KEY=VALUE)
  Q: floats
  R: floats
  goal: floats
  cost_to_go_cut: float
  failure_value: float
