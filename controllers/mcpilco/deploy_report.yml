# MC-PILCO, report-faithful variant (registry mcpilco_report): the report's policies + LQR. Keys as in deploy.yml.
common:
  variant: report              # trained_policies/<robot>/report/policy.npz
  policy: null
  u_max: null
  hold_steps: 10
  use_lqr: true
  rho: null
  # chosen per robot on the validation runs (python -m controllers.mcpilco.validate --robot R --variant report
  # --rho-factors 0.5,1,2,4 --holds 10; trained_policies/<robot>/report/validation.json), not on scoring results:
  # validation avg (perf + rob)/2 at factor 0.5 / 1 / 2 / 4: pendubot 0.263 / 0.403 / 0.431 / 0.471,
  # acrobot 0.030 / 0.123 / 0.153 / 0.253; then factor 8 / 16: pendubot 0.104 / -, acrobot 0.294 / 0.217
  # -> pendubot 4, acrobot 8
  rho_factor: 4.0
  switch_back_distance: null
  rate_limit: null             # Nm per 2 ms step: torque rate limit on the whole controller (controllers/rate_limit.py); null: none
  rate_limit_lqr_steps: null   # the limit acts on the policy and the first N steps on the LQR (null: on every step)
pendubot: {}
acrobot:
  rho_factor: 8.0
types:                       # the type of every option, null defaults included (checked for --set KEY=VALUE)
  variant: str
  policy: path
  u_max: float
  hold_steps: int
  use_lqr: bool
  rho: float
  rho_factor: float
  switch_back_distance: float
  rate_limit: float
  rate_limit_lqr_steps: int
