# MC-PILCO retrained on stage hw (registry name mcpilco_hw): the policy alone, the LQR off (the retraining's
# validation on the hw plant chose level 0 for both robots, recorded in each policy's json: rho_factor 0, use_lqr
# false). Options: controllers/mcpilco/deployment/options.py; the record: docs/notebook/mcpilco/deployments.md#mcpilco_hw.
pendubot:
  policy: trained_policies/pendubot/mcpilco_hw/policy.npz
  use_lqr: false
acrobot:
  policy: trained_policies/acrobot/mcpilco_hw/policy.npz
  use_lqr: false
