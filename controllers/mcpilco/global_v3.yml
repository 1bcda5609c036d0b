# Global MC-PILCO for stage v3 (python -m controllers.mcpilco.train --robot R --stage v3 --init
# trained_policies/R/report/policy.npz; controllers/mcpilco/global_v3.py): keys of loop.py LoopConfig (stage v3),
# `model` (ModelConfig), `opt` (OptConfig), `starts` (global_v3.Starts: the particles' start mixture),
# check_particles and prior_substeps; `common`, then the robot's entry.
# History (trained_policies/README.md): from a random policy at u_M 6 Nm the particle cost fell slowly (lr 0.02:
# 88 -> 82 in 350 steps) or unstably (lr 0.05: pendubot 88 -> 67 in trial 1, then 82 in trial 2; v3 validation
# 0.14), and the acrobot's did not fall at all (u_M 6, lr 0.05, 700 steps). So: u_M 1.5 Nm and a warm start from
# the report variant's policy (which swings up from hanging in about 1.1 s), lr 0.01 as for the robust variant.
common:
  u_max: 1.5
  explore_seconds: 3.0
  trial_seconds: 3.0
  n_trials: 2
  steps: [250, 200]
  model: {n_inducing: 100, hyper_max_points: 500, hyper_steps: 200}
  # horizon 2.0 s (100 steps at 50 Hz), 200 particles: 300 particles and 2.5 s ran at 3.4 s per step on the
  # loaded 2-core machine (about 75 min per robot)
  opt: {n_particles: 200, horizon: 100, lr: 0.01, min_step: 150, num_min_diff_cost: 100, compile: true}
  starts: {hanging: 0.15, pose: 0.35, reset: 0.5, pose_velocity_sigma: 1.0, reset_pool: 2000, reset_from_top: 0.75}
  check_particles: 1000
  prior_substeps: 2    # RK4 steps of the prior mean per 20 ms (global_v3.RK4PriorModel)
  # the deployment's LQR switch region (this x the computed ROA level) absorbing in the particle cost
  # (global_v3.AbsorbingRegion; train.py --region-factor F); null: off, the rollouts as before
  region_rho_factor: null
  region_softness: 0.0 # 0: hard mask; s > 0: sigmoid mask of width s x the level
pendubot: {}
acrobot: {}
