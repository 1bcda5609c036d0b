# MC-PILCO as in the report (registry name mcpilco_report): the report-faithful policy (nominal particles, saturated
# cost) and the LQR. Options: controllers/mcpilco/deployment/options.py; how the switch levels were chosen (validation
# runs, never scoring results): docs/notebook/mcpilco/deployments.md#mcpilco_report.
pendubot:
  policy: trained_policies/pendubot/mcpilco_report/policy.npz
  rho_factor: 4.0
acrobot:
  policy: trained_policies/acrobot/mcpilco_report/policy.npz
  rho_factor: 8.0
