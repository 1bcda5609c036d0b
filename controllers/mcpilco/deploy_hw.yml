# MC-PILCO retrained on the hardware-like plant (registry mcpilco_hw): trained_policies/<robot>/hw/policy.npz + LQR.
# Keys as in deploy.yml. The trial's policy and the switch level were chosen together on hw-plant validation runs
# of their own seed family (controllers/mcpilco/retrain_hw.py; recorded in the policy json: rho_factor, validation),
# never on the hw stage's scoring experiments; rho_factor null takes that recorded level.
common:
  variant: hw                  # trained_policies/<robot>/hw/policy.npz
  policy: null
  u_max: null                  # from the policy's json (the u_M it was retrained with)
  hold_steps: 10
  use_lqr: null                # null: the policy json's validated choice (rho_factor 0 there: the policy alone)
  rho: null
  rho_factor: null             # null: the policy json's validated rho_factor
  switch_back_distance: null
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
