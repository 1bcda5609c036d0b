# MC-PILCO on stage v2 (registry name mcpilco): the options that run, per robot (every option and its default:
# controllers/mcpilco/deployment/options.py). How each value was chosen, on validation runs of their own seed family,
# never on scoring results: docs/notebook/mcpilco/deployments.md#mcpilco (records in docs/notebook/mcpilco/records/).
pendubot:
  policy: trained_policies/pendubot/mcpilco/policy.npz
  recovery_policy: trained_policies/pendubot/mcpilco/recovery_policy.npz
  recovery_after: 0.5
  recovery_brake_energy: 0.1
  brake_head_gate: 0.8
  hold_mode: zoh
  rho_factor: 4.0
  lqr_R: [1.1, 1.1]
  lqr_lead: 0.008
  switch_back_rho_factor: 8.0
  rate_limit: 0.1
  rate_limit_lqr_steps: 25
  velocity_from_positions: 0.0
acrobot:
  policy: trained_policies/acrobot/mcpilco/policy.npz
  recovery_policy: trained_policies/acrobot/mcpilco/recovery_policy.npz
  recovery_after: 2.0
  recovery_brake_energy: 0.5
  balance_head_level: 4.0
  rho_factor: 8.0
  lqr_R: [2.0, 2.0]
  lqr_lead: 0.012
  switch_back_distance: 1.5
  rate_limit: 0.3
  rate_limit_lqr_steps: 5
  velocity_from_positions: 0.0
  delay_compensation: 25
