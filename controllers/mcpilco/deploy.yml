# MC-PILCO policy + LQR (baselines.md D.8, with the project's LQR and its computed region of attraction).
common:
  policy: null                 # null: trained_policies/<robot>/policy.npz; or a path to any compatible npz
  u_max: null                  # Nm; null: from the policy's json (1.5 if there is none)
  hold_steps: 10               # simulator steps per policy update (50 Hz at dt = 2 ms), counted per run
  use_lqr: true                # switch to controllers/lqr.yml's LQR inside the region of attraction
  rho: null                    # null: controllers.roa.region_of_attraction(robot)
  # switch to the LQR when (y-g)^T S (y-g) < rho_factor * rho (1: exactly the computed ROA). 4 = twice its radius:
  # measured with the policies of commit 82ef1d4 (python -m scoring.run, seed 0), performance / robustness:
  #   pendubot  factor 1: 0.481 / 0.581   factor 4: 0.506 / 0.638   factor 8: 0.217 / 0.439
  #   acrobot   factor 1: 0.377 / 0.209   factor 4: 0.370 / 0.392   factor 8: 0.361 / 0.438 (16: nominal run fails)
  rho_factor: 4.0
  switch_back_distance: null   # rad: back to the policy when the wrapped q1 is farther than this from the top; null: never
pendubot: {}
acrobot: {}
types:                       # the type of every option, null defaults included (checked for --set KEY=VALUE)
  policy: path
  u_max: float
  hold_steps: int
  use_lqr: bool
  rho: float
  rho_factor: float
  switch_back_distance: float
