# MC-PILCO global policy for stage v3 (registry mcpilco_global): trained_policies/<robot>/global/ + LQR, with a
# switch back to the policy when the state leaves a larger region (after a v3 reset the LQR must hand back).
# Keys as in deploy.yml.
common:
  variant: global              # trained_policies/<robot>/global/policy.npz
  policy: null
  u_max: null                  # from the policy's json (6 Nm)
  hold_steps: 10
  use_lqr: true
  rho: null
  rho_factor: 1.0              # PLACEHOLDER: chosen on validation below
  switch_back_distance: null
  switch_back_rho_factor: 4.0  # PLACEHOLDER: back to the policy when (y-g)^T S (y-g) > this x the switch level
  brake_energy: 1.0            # PLACEHOLDER: J above the upright's energy where the policy brakes (deploy.EnergyBrake)
  brake_torque: 6.0            # Nm, the v3 / v2 / hw torque limit of the active joint
pendubot: {}
acrobot: {}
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
