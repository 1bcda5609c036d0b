# MC-PILCO global policy for stage v3 (registry mcpilco_global): trained_policies/<robot>/global/ + LQR, with a
# switch back to the policy when the state leaves a larger region (after a v3 reset the LQR must hand back) and an
# energy brake (deploy.EnergyBrake). Keys as in deploy.yml, plus switch_back_rho_factor, brake_energy, brake_torque.
# Chosen on v3 validation episodes (python -m controllers.mcpilco.validate_v3, root seed 90009009, not a scored
# seed), never on scoring results; the run (which continuation of the training) too (trained_policies/README.md):
#   pendubot: runs 1-4 at their best validated setting 0.291 / 0.342 / 0.386 / 0.378 -> run 3 (global/), at
#     rho_factor 8, back 5, brake 0.1 (grids: global/validation_v3_grid{2,3}.json)
#   acrobot: runs 1-2: 0.209 / 0.202 (and a seed-1 continuation 0.185) -> run 1 (global/), at rho_factor 4,
#     back 2, brake 0.5 (grids: global/validation_v3_grid{1,2}.json)
common:
  variant: global              # trained_policies/<robot>/global/policy.npz (the training's pick, trial 2 of each run)
  policy: null
  u_max: null                  # from the policy's json (1.5 Nm)
  hold_steps: 10
  use_lqr: true
  rho: null
  rho_factor: 8.0
  switch_back_distance: null
  switch_back_rho_factor: 5.0  # back to the policy when (y-g)^T S (y-g) > this x the switch level
  brake_energy: 0.1            # J above the upright's energy from which the policy brakes (deploy.EnergyBrake)
  brake_torque: 6.0            # Nm, the v3 / v2 / hw torque limit of the active joint
  lqr_Q: null                  # the stabiliser's Q / R diagonals; null: controllers/lqr.yml's
  lqr_R: null
# 21 Dec: continuations with a larger torque bound (train --stage v3 --u-max U, trained_policies/README.md "Global
# variant", "A larger torque bound"), chosen on v3 validation episodes by a rule written before the second grid:
# the best row of a run's first grid (10 episodes, root seed 90009009) is re-run on 20 fresh episodes (validation
# seed 1, root 90009010) and replaces the deployment if its mean there is higher
pendubot:
  # u_M 3 from global/, then 6 three times (global_runs/u3, u6, u6b, then global_u6/): trial 1 of the last at
  # rho 12, back 5, brake 0.5: 0.484 on the 20 fresh episodes against 0.472 for u6b's trial 1 (rho 12, back 3,
  # brake 0.1; deployed before it), 0.446 / 0.444 for u6 / u3; global/: 0.368 on the first grid's episodes
  # Then (second session of 21 Dec) a chain of 19 continuations from it (global_chain/u6e ... u6w, each from the
  # one before; the runs after u6w and 4 side branches are not shipped): u6w's trial 1 at rho 8, back 3, brake 0.5:
  # 0.573 on the fresh episodes, the highest of the 24 runs (trained_policies/README.md)
  policy: trained_policies/pendubot/global_chain/u6w/trials/trial_1.npz
  rho_factor: 8.0
  switch_back_rho_factor: 3.0
  brake_energy: 0.5
acrobot:
  # u_M 6 from global/ (global_runs/u6: 0.218 on the fresh episodes, against 0.177 for global/), then u_M 6 twice
  # more (global_runs/u6b: trial 1, 0.268; global_u6/: trial 1, 0.276; a u_M 3 continuation: 0.213 on the first
  # grid, not kept). Then (second session of 21 Dec) a wider settings grid on global_u6/ (0.289 at rho 16, back 2,
  # R 1) and a chain of continuations (global_chain/u6d, u6e, u6f, ...): u6f's trial 1 at rho 8, back 2, brake
  # 0.5: 0.321 on the fresh episodes; the runs after it validated lower (trained_policies/README.md); then a
  # settings grid on it (global_chain/u6f/validation_v3_wide*.json): rho 12, back 2, brake 0.5: 0.328
  policy: trained_policies/acrobot/global_chain/u6f/trials/trial_1.npz
  rho_factor: 12.0
  switch_back_rho_factor: 2.0
  brake_energy: 0.5
types:                       # the type of every option, null defaults included (checked for --set KEY=VALUE)
  variant: str
  policy: path
  u_max: float
  hold_steps: int
  use_lqr: bool
  rho: float
  rho_factor: float
  switch_back_distance: float
  switch_back_rho_factor: float
  brake_energy: float
  brake_torque: float
  lqr_Q: floats
  lqr_R: floats
