# MC-PILCO global policy for stage v3 (registry mcpilco_global): trained_policies/<robot>/global/ + LQR, with a
# switch back to the policy when the state leaves a larger region (after a v3 reset the LQR must hand back) and an
# energy brake (deploy.EnergyBrake). Keys as in deploy.yml, plus switch_back_rho_factor, brake_energy, brake_torque.
# Chosen on v3 validation episodes (python -m controllers.mcpilco.validate_v3, root seed 90009009, not a scored
# seed; trained_policies/<robot>/global/validation_v3_grid{1,2}.json), never on scoring results:
#   grid 1 (trial 2, 3 episodes): rho_factor 4, 8 x back 2, 3 x brake 0.25, 0.5 (pendubot) / 0.5, 1 (acrobot)
#   grid 2 (trials 1, 2, 5 episodes): pendubot rho 8, 16 x back 3, 5 x brake 0.1, 0.25 -> trial 2, 8, 3, 0.25
#   (0.291); acrobot rho 2, 4 x back 1.5, 2 x brake 0.25, 0.5 -> trial 2, 4, 2, 0.5 (0.209)
common:
  variant: global              # trained_policies/<robot>/global/policy.npz (the training's pick, trial 2 for both)
  policy: null
  u_max: null                  # from the policy's json (1.5 Nm)
  hold_steps: 10
  use_lqr: true
  rho: null
  rho_factor: 8.0
  switch_back_distance: null
  switch_back_rho_factor: 3.0  # back to the policy when (y-g)^T S (y-g) > this x the switch level
  brake_energy: 0.25           # J above the upright's energy from which the policy brakes (deploy.EnergyBrake)
  brake_torque: 6.0            # Nm, the v3 / v2 / hw torque limit of the active joint
pendubot: {}
acrobot:
  rho_factor: 4.0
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
