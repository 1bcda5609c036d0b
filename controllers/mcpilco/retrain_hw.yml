# Retraining MC-PILCO on the hardware-like plant (python -m controllers.mcpilco.train --robot R --stage hw --init ...;
# controllers/mcpilco/retrain_hw.py). Keys of retrain_hw.HWConfig, with `model` (ModelConfig) and `opt` (OptConfig)
# as mappings; `common` for both robots, a robot's own entry on top. Budget of issue 12 item 5: <= 3 trials and
# <= 10 s of interaction with the hw plant in total (the initial policy's data run included).
common:
  # u_M 3 Nm, not the v2 policies' 1.5: the initial policies at u_M 1.5 / 2 / 2.5 / 3 on 20 hw validation runs
  # (own seed family): pendubot mean 0.000 / 0.005 / 0.000 / 0.033, acrobot 0 at every u_M; at 1.5 the pendubot's
  # initial policy does not leave the bottom on the hw plant (friction), at 3 its first hw run reaches the top
  # (u = u_M tanh(a / u_M): the same policy, less saturated)
  u_max: 3.0
  init_seconds: 2.5          # the initial policy's run on the hw plant (data; no random exploration)
  trial_seconds: 2.5
  n_trials: 3                # 2.5 + 3 x 2.5 = 10 s of interaction
  steps: [200]               # optimisation steps per trial (the last entry repeats)
  randomise: retrain_hw_randomise.yml   # robust.yml's randomised particles without its score-cost terms (see there)
  n_validation: 20           # hw-plant validation runs per candidate (own seed family, not the stage's experiments)
  # switch levels (x the computed ROA) validated with every trial's policy; 0 = the policy alone (no LQR: the
  # project's LQR is designed on the frictionless design model); ties go to the earlier trial, then the lower level
  rho_factors: [0, 1, 2, 4, 8]
  model: {n_inducing: 100, hyper_max_points: 500, hyper_steps: 200}
  opt: {n_particles: 200, horizon: 100, lr: 0.01, min_step: 150, num_min_diff_cost: 100, compile: true}
pendubot: {}
acrobot: {}
