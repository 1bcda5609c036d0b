# MC-PILCO, report-faithful variant (registry mcpilco_report): the report's policies + LQR. Keys as in deploy.yml.
common:
  variant: report              # trained_policies/<robot>/report/policy.npz
  policy: null
  u_max: null
  hold_steps: 10
  use_lqr: true
  rho: null
  # chosen per robot on the validation runs (python -m controllers.mcpilco.validate --variant report,
  # trained_policies/<robot>/report/validation.json), not on scoring results
  rho_factor: 1.0
  switch_back_distance: null
pendubot: {}
acrobot: {}
