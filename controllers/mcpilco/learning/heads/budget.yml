# The pendubot pipeline's balance head: default.yml's head, one trial of 20 steps (the deployment uses the head's
# initial policy, trial 0). Why: docs/notebook/mcpilco/training.md.
sigma: [0.5, 0.5, 3.0, 3.0]
init_lqr:
  Q: [0.97, 0.93, 0.39, 0.26]
  R: 3.0
freeze_rbf: true
freeze_widths: true
n_trials: 1
steps: 20
