# head_acrobot.yml's head (R 1.1, sigma 0.3 / 2) for the training pipeline (controllers/mcpilco/learning/pipeline.yml): one
# trial of 20 optimisation steps, because the deployment uses the head's initial policy (trials/trial_0.npz: the
# learnt model's LQR gain, computed after the first model fit, before any optimisation, so the same as
# head_acrobot.yml's trial 0 for the same seed and data; trained_policies/acrobot/balance/policy.npz is that trial 0).
# 3 s exploration + 3 s run of the initial policy + 1 x 3 s trial = 9 s of interaction.
sigma: [0.3, 0.3, 2.0, 2.0]
init_lqr:
  Q: [0.97, 0.93, 0.39, 0.26]
  R: 1.1
freeze_rbf: true
freeze_widths: true
n_trials: 1
steps: 20
