# The acrobot's balance head for `train --balance-head controllers/mcpilco/learning/selfbalance/head_acrobot.yml`: as
# head.yml, with R and sigma from the acrobot's own pre-training grid
# (trained_policies/acrobot/balance_grid/validation_init_grid.json: the recovery policy with a head of the
# prior-mean model's LQR gain, R 0.11, 1.1, 3.0 x sigma (0.3, 0.3, 2, 2), (0.5, 0.5, 3, 3)): R 1.1 with sigma 0.3
# gave the highest policy-only validation avg (0.053; every candidate <= 0.053, no balancing yet) and 0.558 with the
# LQR (the deployed plain policy: 0.558).
sigma: [0.3, 0.3, 2.0, 2.0]
init_lqr:
  Q: [0.97, 0.93, 0.39, 0.26]
  R: 1.1
freeze_rbf: true
freeze_widths: true
n_trials: 2
steps: 400
