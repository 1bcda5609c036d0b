# Retraining MC-PILCO on the hardware-like plant (python -m controllers.mcpilco.train --robot R --stage hw --init ...;
# controllers/mcpilco/retrain_hw.py). Keys of retrain_hw.HWConfig, with `model` (ModelConfig) and `opt` (OptConfig)
# as mappings; `common` for both robots, a robot's own entry on top. Budget of issue 12 item 5: <= 3 trials and
# <= 10 s of interaction with the hw plant in total (the initial policy's data run included).
common:
  u_max: 1.5                 # the warm start's u_M (the shipped policies are 1.5 Nm policies)
  init_seconds: 2.5          # the initial policy's run on the hw plant (data; no random exploration)
  trial_seconds: 2.5
  n_trials: 3                # 2.5 + 3 x 2.5 = 10 s of interaction
  steps: [200]               # optimisation steps per trial (the last entry repeats)
  randomise: robust.yml      # randomised particles (robust.yml beside this file) or null: the report's particles
  n_validation: 20           # hw-plant validation runs per candidate (own seed family, not the stage's experiments)
  rho_factors: [1, 2, 4, 8]   # switch levels (x the computed ROA) validated with every trial's policy (null: deploy.yml's)
  model: {n_inducing: 100, hyper_max_points: 500, hyper_steps: 200}
  opt: {n_particles: 200, horizon: 100, lr: 0.01, min_step: 150, num_min_diff_cost: 100, compile: true}
pendubot: {}
acrobot: {}
