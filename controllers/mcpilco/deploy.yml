# MC-PILCO (robust variant) policy + LQR (baselines.md D.8, with the project's LQR and its computed region of attraction).
common:
  variant: robust              # policy folder trained_policies/<robot>/<variant>/
  policy: null                 # null: trained_policies/<robot>/<variant>/policy.npz; or a path to any compatible npz
  u_max: null                  # Nm; null: from the policy's json (1.5 if there is none)
  hold_steps: 10               # simulator steps per policy update (50 Hz at dt = 2 ms), counted per run
  use_lqr: true                # switch to controllers/lqr.yml's LQR inside the region of attraction
  rho: null                    # null: controllers.roa.region_of_attraction(robot)
  # switch to the LQR when (y-g)^T S (y-g) < rho_factor * rho (1: exactly the computed ROA); chosen per robot on
  # the validation runs (python -m controllers.mcpilco.validate, trained_policies/<robot>/robust/validation.json)
  rho_factor: 1.0
  switch_back_distance: null   # rad: back to the policy when the wrapped q1 is farther than this from the top; null: never
pendubot: {}
acrobot: {}
