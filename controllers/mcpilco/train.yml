# MC-PILCO training settings (python -m controllers.mcpilco.train), per variant and robot: keys of
# controllers/mcpilco/loop.py LoopConfig, with `model` (ModelConfig) and `opt` (OptConfig) as mappings; anything not
# given takes the dataclass default. `common` applies to both robots of a variant, a robot's own entry on top.
report:
  common:
    explore_seconds: 3.0
    n_trials: 6
    model: {n_inducing: 100, hyper_max_points: 500, hyper_steps: 200}
    # horizon 2.0 s (100 steps at 50 Hz), not the report's 3.0 s: with 3.0 s the pendubot optimisation settled on
    # swing-ups at 2.0-2.2 s (three seeds/settings); with 2.0 s it found 1.1 s (see trained_policies/README.md)
    opt: {n_particles: 200, horizon: 100, lr: 0.02, min_step: 150, num_min_diff_cost: 100, compile: true}
  pendubot:
    trial_seconds: 3.0
    steps: [350, 300]
    n_starts: 4          # multi-start: only about 1 random start in 4-5 found the fast swing-up basin
    start_steps: 150
  acrobot:
    trial_seconds: 2.0
    steps: [500, 350]
robust:
  # u_M = 1.5 Nm as in the report (the report's policy run at u_M = 3 Nm spins at about 30 rad/s instead of
  # swinging up, so the warm start needs its u_M); horizon 2.0 s (2.5 s: slower per step and the first run swung up
  # at 2.3 s); 3 s trials (the real runs show the balancing); randomised particles and score cost from robust.yml;
  # the initial policy is the report variant's (--init; from a random policy the randomised optimisation did not
  # leave the hanging state within 250 steps on either robot)
  common:
    u_max: 1.5
    curriculum_trials: 0
    explore_seconds: 3.0
    trial_seconds: 3.0
    n_trials: 4
    steps: [250]
    model: {n_inducing: 100, hyper_max_points: 500, hyper_steps: 200}
    opt: {n_particles: 200, horizon: 100, lr: 0.01, min_step: 150, num_min_diff_cost: 100, compile: true}
  pendubot: {}
  acrobot: {}
