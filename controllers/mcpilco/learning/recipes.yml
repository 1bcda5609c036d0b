# MC-PILCO's training recipes (python -m controllers.mcpilco.train), every setting in one place. A recipe is `base`,
# then its `common` entry, then its robot's entry (each replacing keys of the one before). Every key's type and
# meaning: controllers/mcpilco/learning/settings.py; why these values: docs/notebook/mcpilco/training.md.
base:
  stage: v2
  u_max: 1.5                 # 25 % of the torque limit, as in the report
  n_basis: 200
  explore_seconds: 3.0
  init_seconds: 0.0
  trial_seconds: 3.0
  n_trials: 4
  steps: [250]
  n_starts: 1
  start_steps: 150
  curriculum_trials: 0
  choice: real_cost
  check_particles: 400
  randomise: null
  starts: null
  region_rho_factor: null
  region_softness: 0.0
  robot_budget_s: 60.0
  stabiliser: null
  flush_subnormals: true
  balance_head: null
  along_policy_part: false
  model: {Ts: 0.02, n_inducing: 100, hyper_max_points: 500, hyper_steps: 200, hyper_lr: 0.05,
          inducing_threshold: 0.0, prior_substeps: 0}
  opt: {n_particles: 200, horizon: 100, x0_var: 1.0e-4, cost_lc: 3.0, lr: 0.01, max_steps: 600, p_drop: 0.25,
        p_drop_reduction: 0.125, alpha: 0.99, min_diff_cost: 0.08, num_min_diff_cost: 100, min_step: 150,
        lr_reduction_ratio: 0.5, lr_min: 0.0025, clip_factor: 5.0, max_nan_retries: 10, compile: true,
        hold_mode: zoh}
# stage v2 from a random policy: the report's MC-PILCO (nominal particles, saturated cost; registry mcpilco_report)
report:
  common: {n_trials: 6, opt: {lr: 0.02}}
  pendubot: {steps: [350, 300], n_starts: 4}
  acrobot: {trial_seconds: 2.0, steps: [500, 350]}
# stage v2 from a policy (by default the report recipe's): randomised particles and score-following cost, the kept
# trial chosen in the model (the main and recovery policies of mcpilco)
robust:
  common: {init_seconds: 3.0, choice: model_check, randomise: robust.yml}
# stage v3: a policy that swings up from any state (registry mcpilco_global)
global:
  common:
    stage: v3
    n_trials: 2
    steps: [250, 200]
    choice: model_check
    check_particles: 1000
    starts: {hanging: 0.15, pose: 0.35, reset: 0.5, pose_velocity_sigma: 1.0, reset_pool: 2000, reset_from_top: 0.75,
             reset_sigma: [0.02, 0.02, 0.2, 0.2]}
    model: {prior_substeps: 2}
# stage hw or a user's stage file: a robot learnt through simulator.robot.Robot (every second on its clock, at most
# robot_budget_s), from --init or a random policy; the kept trial chosen in the learnt model; the stabiliser (both
# motors) and its switch level designed on the learnt model (learning/stabiliser.py), in the trials too, where it
# takes over from level 8 at least; the deployment switches at the largest level the trials held (held_seconds),
# with the policy of one of the trials that held (choose_held)
hw:
  common:
    stage: hw
    u_max: 3.0
    explore_seconds: 0.0
    init_seconds: 2.5
    trial_seconds: 5.0
    n_trials: 4
    steps: [200]
    choice: model_check
    randomise: hw.yml
    flush_subnormals: false
    stabiliser: {Q: [0.97, 0.93, 0.39, 0.26], R: [0.11, 0.11], dx: [0.05, 0.05, 0.3, 0.3], du: 0.2,
                 levels: [0.25, 0.5, 1.0, 2.0, 4.0, 8.0], n_starts: 32, seconds: 2.0, in_trials: true,
                 trial_level: 8.0, held_seconds: 1.0, choose_held: true}
