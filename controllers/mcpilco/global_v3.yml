# Global MC-PILCO for stage v3 (python -m controllers.mcpilco.train --robot R --stage v3; controllers/mcpilco/
# global_v3.py): keys of loop.py LoopConfig (stage v3), `model` (ModelConfig), `opt` (OptConfig), `starts`
# (global_v3.Starts: the particles' start mixture) and check_particles; `common`, then the robot's entry.
common:
  # u_M = 6 Nm, the v3 torque limit: the reset hands over at q1' of 20-30 rad/s, which 1.5 Nm brakes only slowly
  u_max: 6.0
  explore_seconds: 3.0
  trial_seconds: 3.0
  n_trials: 3
  steps: [300, 200]
  model: {n_inducing: 100, hyper_max_points: 500, hyper_steps: 200}
  # horizon 2.0 s (100 steps at 50 Hz), 200 particles: 300 particles and 2.5 s ran at 3.4 s per step on the
  # loaded 2-core machine (about 75 min per robot); this is about 2x faster. lr 0.05: the weights scale with u_M
  # (U(-u_M, u_M) at the start), and at lr 0.02 the first run's particle cost fell only from 88 to 82 in 350 steps
  opt: {n_particles: 200, horizon: 100, lr: 0.05, min_step: 150, num_min_diff_cost: 100, compile: true}
  starts: {hanging: 0.15, pose: 0.35, reset: 0.5, pose_velocity_sigma: 1.0, reset_pool: 2000, reset_from_top: 0.75}
  check_particles: 1000
  prior_substeps: 2    # RK4 steps of the prior mean per 20 ms (global_v3.RK4PriorModel)
pendubot: {}
# acrobot: with the common settings (u_M 6, lr 0.05) the particle cost did not fall in 700 steps (87.9 -> 89.5, no
# real swing-up); second run: u_M 3 Nm, lr 0.03, more hanging particles
acrobot:
  u_max: 3.0
  opt: {lr: 0.03}
  starts: {hanging: 0.3, pose: 0.3, reset: 0.4}
