# MC-PILCO's global policy for stage v3 (registry name mcpilco_global): a swing-up from any state, the LQR, the
# switch back when the state leaves a larger region, and an energy brake. Options:
# controllers/mcpilco/deployment/options.py; how they were chosen (v3 validation episodes, root seed 90009009 and
# 90009010, never scoring results): docs/notebook/mcpilco/deployments.md#mcpilco_global.
common:
  brake_energy: 0.5
  brake_torque: 6.0
pendubot:
  policy: trained_policies/pendubot/mcpilco_global/policy.npz
  rho_factor: 8.0
  switch_back_rho_factor: 3.0
acrobot:
  policy: trained_policies/acrobot/mcpilco_global/policy.npz
  rho_factor: 12.0
  switch_back_rho_factor: 2.0
