# The acrobot pipeline's balance head: R 1.1, narrower gates, one trial of 20 steps (the deployment uses trial 0).
# Why: docs/notebook/mcpilco/training.md.
sigma: [0.3, 0.3, 2.0, 2.0]
init_lqr:
  Q: [0.97, 0.93, 0.39, 0.26]
  R: 1.1
freeze_rbf: true
freeze_widths: true
n_trials: 1
steps: 20
