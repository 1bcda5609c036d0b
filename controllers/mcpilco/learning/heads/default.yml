# The default balance head of `train --balance-head` (controllers/mcpilco/learning/head.py): gate widths, the
# initial gain from the learnt model's LQR (lqr.yml's Q, this R), only the gain trained, 2 trials of 400 steps.
# Why: docs/notebook/mcpilco/training.md.
sigma: [0.5, 0.5, 3.0, 3.0]
init_lqr:
  Q: [0.97, 0.93, 0.39, 0.26]
  R: 3.0
freeze_rbf: true
freeze_widths: true
n_trials: 2
steps: 400
