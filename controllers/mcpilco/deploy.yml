# MC-PILCO (robust variant) policy + LQR (baselines.md D.8, with the project's LQR and its computed region of attraction).
common:
  variant: robust              # policy folder trained_policies/<robot>/<variant>/
  policy: null                 # null: trained_policies/<robot>/<variant>/policy.npz; or a path to any compatible npz
  u_max: null                  # Nm; null: from the policy's json (1.5 if there is none)
  hold_steps: 10               # simulator steps per policy update (50 Hz at dt = 2 ms), counted per run
  hold_mode: null              # zoh | ramp (first-order hold from the previous command); null: the policy json's (zoh if none)
  use_lqr: true                # switch to controllers/lqr.yml's LQR inside the region of attraction
  rho: null                    # null: controllers.roa.region_of_attraction(robot)
  # switch to the LQR when (y-g)^T S (y-g) < rho_factor * rho (1: exactly the computed ROA). Chosen, with the
  # trial's policy and hold_steps, on the validation runs (python -m controllers.mcpilco.validate --robot R
  # --variant robust --policy trained_policies/R/robust/trials/trial_K.npz --rho-factors 1,2,4 --holds 10,1;
  # trained_policies/R/robust/validation_trial_K.json), never on scoring results: best avg (perf + rob)/2 was
  # pendubot trial 1 at factor 4, hold 10 (0.490; factor 8: 0.116), acrobot trial 4 at factor 4, hold 10 (0.373),
  # then factors 8 / 16 for that choice: 0.386 / 0.372 -> acrobot 8 (kept in the later grids at n 100 below)
  rho_factor: 4.0
  switch_back_distance: null   # rad: back to the policy when the wrapped q1 is farther than this from the top; null: never
  rate_limit: null             # Nm per 2 ms step: torque rate limit (controllers/rate_limit.py); null: none
  rate_limit_lqr_steps: null   # the limit acts on the policy and the first N steps on the LQR (null: on every step)
  switch_back_rho_factor: null # back to the policy when (y-g)^T S (y-g) > this x the switch level; null: never
  recovery_policy: null        # a second policy npz (e.g. trained_policies/<robot>/global/policy.npz); null: none
  recovery_after: null         # s: from then on new policy actions come from recovery_policy (null with a policy: 0)
  recovery_brake_energy: null  # J: energy brake (deploy.EnergyBrake) on the recovery policy; null: none
  brake_torque: null           # Nm of the brakes; null: the policy's u_max
  brake_head_gate: null        # the brakes do not act where the braked policy's balance head has its gate above
                               # this (deploy.EnergyBrake; in (0, 1]); null: they act wherever the energy is over
  velocity_from_positions: null # the measured velocity's weight a in a v_meas + (1 - a) dq/dt (the positions'
                               # difference quotient, controllers/velocity_estimate.py) fed to policy and LQR; null: off
  lqr_Q: null                  # the stabiliser's Q / R diagonals; null: controllers/lqr.yml's (its ROA: controllers/roa.py)
  lqr_R: null
  lqr_lead: null               # s: the LQR sees the state predicted this far ahead (controllers/mcpilco/lead.py); null: off
  delay_compensation: null     # steps: a measurement delay up to this many is identified and predicted over
                               # (controllers/mcpilco/delay.py); null: off
  balance_head_level: null     # both policies get, in place of their own head, the stabiliser's design (lqr_Q / lqr_R
                               # on the prior-mean model) as a balance head gated by exp(-1/2 e^T S e / (level rho))
                               # (deploy.gated_head); null: the policies' own heads
# Per robot, chosen on the validation runs (python -m controllers.mcpilco.validate, n 100, n-perf 100; the json
# files named below; README: trained_policies/README.md), never on scoring results. A key given again further
# down replaces the earlier one (each round's comment and value are kept as its record):
pendubot:
  # the cost-only training row (robust loop, score-aware cost, no randomisation) validated best: 0.505 against
  # 0.486 for the randomised run's best trial (trial 1 + rate limit 0.05 + switch back 1.5); the rate limit and the
  # switch back did not help it (best 0.504) -> no limit (ablation_cost/validation_deploy.json,
  # robust/validation_trial_1_deploy.json)
  policy: trained_policies/pendubot/ablation_cost/policy.npz
  # third round: a recovery policy (the global v3 policy with its energy brake) from 1.5 s on, the switch back when
  # the state leaves 8 x the switch level, and the rate limit 0.5 Nm/step on the policy and the first 25 LQR steps:
  # 0.636 against 0.505 (ablation_cost/validation_recovery_{1,2,3,4}.json: recovery after / brake / back, then rho
  # and earlier times, then the rate limit on the handover)
  recovery_policy: trained_policies/pendubot/global/policy.npz
  recovery_after: 1.5
  recovery_brake_energy: 0.1
  switch_back_rho_factor: 8.0
  # (third round: rate limit 0.5 on the first 25 LQR steps; replaced in the fourth round, below)
  # and a softer stabiliser of its own, R = 1.1 (10 x lqr.yml's; its ROA computed and cached in
  # controllers/data/roa_pendubot_b275e200130295e1.json): 0.660 against 0.636 (validation_recovery_5.json: R none,
  # 0.33, 1.1, 3.3 x rho 2, 4, 8; the delay family 0.56 -> 0.85)
  lqr_R: [1.1, 1.1]
  # fourth round, on the revised criterion (performance runs within +-1 % of the nominal plant, --perf-spread 0.01;
  # the third round's choice: 0.719 there): rate limit 0.2 Nm/step on the policy and the first 10 LQR steps, with
  # the first-order hold: 0.737 (ablation_cost/validation_round4_{1,2,3,4}.json: rho x R, then rate x LQR steps x
  # hold mode, then the edge of that grid, then rho x R again)
  rate_limit: 0.2
  rate_limit_lqr_steps: 10
  hold_mode: ramp
  # fifth round: the recovery policy with a balance head (trained_policies/pendubot/balance/, train --balance-head;
  # rule written before the grid: among the candidates within 0.016 of the best validation avg with the LQR, the
  # highest policy-only avg): trial 0, the head's initial policy (gain: the learnt model's LQR), 0.732 with the LQR
  # (the plain global policy 0.737, trials 1 / 2: 0.723 / 0.727) and 0.201 policy-only (plain 0.062, trials 1 / 2:
  # 0.138 / 0.029) (balance/validation_round5.json)
  recovery_policy: trained_policies/pendubot/balance/trials/trial_0.npz
  # sixth round: velocities from the positions (velocity_from_positions 0: the three-point quotient alone; the
  # rule, written down after the blend and rho x R grids but before the handover grid below: an option changes only
  # where a candidate validates more than one standard error, about 0.016, above the deployed one): 0.755 against 0.732 (none; blend 0.2 / 0.5: 0.749 / 0.747; the measurement-
  # noise family 0.79 -> 1.00); rho 2, 4, 8 x R 0.33, 1.1 with it: the deployed rho 4, R 1.1 stays best
  # (ablation_cost/validation_round6_{1,2}.json)
  velocity_from_positions: 0.0
  # seventh round: the LQR's lead (controllers/mcpilco/lead.py). 12 ms failed the acrobot's rule below here (0.743
  # -> 0.749 on validation seed 2 at n 300, ablation_cost/validation_round7_lead_seed2.json); 8 ms had done better
  # on seed 0 (0.755 -> 0.767, ablation_cost/validation_round7_lead.json), so a second rule, written before its
  # test: adopt 8 ms if on validation seed 3 (unseen) at n 300 it beats the deployed row by more than 0.009: 0.738
  # -> 0.754 (delay family 0.773 -> 0.940), adopted (ablation_cost/validation_round7_lead_seed3.json)
  lqr_lead: 0.008
  # tenth round: the recovery policy's energy brake (0.1 J) overrode its balance head at the top: a swing-up that
  # arrives with some speed is over the margin, so the brake's -1.5 sign(q1') fought the head's catch (policy-only
  # nominal run of the budget deployment, pipeline_seed0_starts12/: caught at 1.5 s, lost at 1.52 s). With
  # brake_head_gate 0.5 the brake is off where the head's gate is above 0.5. Rule written before its test: adopt it
  # on a robot where, on validation seed 6 (unseen) at n 300, n-perf 100, the avg with the LQR is at most 0.009
  # below the deployed row's and the policy-only avg is higher: with the LQR 0.7559 -> 0.7564, policy-only 0.259 ->
  # 0.289, adopted (the acrobot's rows were unchanged to 4 digits, not adopted;
  # ablation_cost/validation_round10_brake_gate_seed6.json)
  brake_head_gate: 0.5
  # twelfth round: issue 9 asks for a shipped deployment trained in at most 30 min and 60 s of interaction; the
  # files above need 75 s (their recovery policy comes from three global runs). So, for that requirement and not
  # for any result, the files are the budget pipeline's seed-0 run, every option above unchanged
  # (pipeline_seed0_starts12/deployment.json: 22.8 min, 57 s; it validated 0.717 against the 75 s files' 0.755,
  # validation_rule_seed5.json; trained_policies/README.md, twelfth round)
  policy: trained_policies/pendubot/pipeline_seed0_starts12/main/policy.npz
  recovery_policy: trained_policies/pendubot/pipeline_seed0_starts12/head/trials/trial_0.npz
  # fourteenth round: rho x R x lead, then the switch back, re-chosen for these files: the deployed ones stay
  # (pipeline_seed0_starts12/validation_round14_options_seed0.json). Fifteenth round, rule written before the grid:
  # recovery_after x rate_limit x rate_limit_lqr_steps x hold_mode (3 x 3 x 3 x 2) on validation seed 0, best avg
  # with the LQR (0.7469 against the deployed 0.7176); adopted if on seed 8 (unseen) it beats the deployed row by
  # more than 0.009 with the LQR and its policy-only avg is at least the deployed's - 0.009: 0.7233 -> 0.7392,
  # policy-only 0.157 -> 0.234 (performance-run successes 0.19 -> 0.51), adopted
  # (pipeline_seed0_starts12/validation_round15_{seed0,seed8}.json)
  recovery_after: 1.0
  rate_limit: 0.1
  rate_limit_lqr_steps: 25
  hold_mode: zoh
  # sixteenth round, rule written before the grid: for a policy-only run that succeeds more reliably,
  # recovery_after {0.5, 1} x rate_limit {0.05, 0.1} x hold_mode x recovery_brake_energy {0.1, 0.3} x
  # brake_head_gate {0.5, 0.8} on validation seed 0, with the LQR and without; among the candidates within 0.009 of
  # the best avg with the LQR, the highest policy-only performance-run success rate: recovery 0.5 s, gate 0.8 (0.65
  # against 0.43; with the LQR 0.7578 against 0.7469); adopted if on seed 9 (unseen) that rate beats the deployed
  # row's by more than 0.05 and the avg with the LQR is at least the deployed's - 0.009: 0.48 -> 0.71, 0.7493 ->
  # 0.7584, adopted (pipeline_seed0_starts12/validation_round16_{seed0,seed9}.json)
  recovery_after: 0.5
  brake_head_gate: 0.8
acrobot:
  # randomised run, trial 4 at 8 x the ROA; rate limit 0.2 Nm/step on the policy (not on the LQR) and back to the
  # policy beyond 1.5 rad: 0.428 against 0.376 without (robust/validation_trial_4_deploy.json; the cost-only row
  # validated 0.338 at best)
  policy: trained_policies/acrobot/robust/trials/trial_4.npz
  rho_factor: 8.0              # 8, then 12 after the stabiliser's second grid (below), 8 again in the fourth round
  rate_limit: 0.3              # 0.2 until the fourth round
  rate_limit_lqr_steps: 0
  switch_back_distance: 1.5
  # third round: the recovery policy (acrobot/global/policy.npz, energy brake 0.5 J) from 2.5 s on: 0.480 against
  # 0.428 (robust/validation_trial_4_recovery_{1,2,3}.json; a switch back on leaving a region and a limit on the
  # handover did not help)
  recovery_policy: trained_policies/acrobot/global/policy.npz
  recovery_after: 2.0          # 2.5 until the fourth round
  recovery_brake_energy: 0.5
  # and a softer stabiliser: R = 1.1 at rho 8: 0.510 against 0.480 (validation_trial_4_recovery_4.json: R none,
  # 0.33, 1.1, 3.3 x rho 4, 8, 16); second grid R 0.66, 1.1, 2.0 x rho 6, 8, 12, then 16, 24 for R 2.0: R 2.0 at
  # rho 12, 0.518 (..._recovery_5.json, _6.json; its ROA cached in controllers/data/roa_acrobot_<S hash>.json)
  lqr_R: [2.0, 2.0]
  # fourth round, on the revised criterion (performance runs within +-1 %, --perf-spread 0.01; the third round's
  # choice: 0.512 there): rho 8 with R 2.0 (0.543), then rate limit 0.3 on the policy, switch back 1.5 rad and the
  # recovery from 2.0 s: 0.558 (robust/validation_trial_4_round4_{1,2,3,4}.json; the handover limit and the
  # first-order hold validated lower)
  # fifth round (the pendubot's rule, written before the grids): the recovery policy with a balance head,
  # balance/policy.npz (trial 0, the head's initial policy: the learnt model's LQR gain), 0.547 with the LQR (the
  # plain global policy 0.558, trials 1 / 2: 0.549 / 0.550) and 0.120 policy-only (plain 0.097, trials 1 / 2: 0.015
  # / 0.016) (balance/validation_round5.json); it does not balance the acrobot by itself
  recovery_policy: trained_policies/acrobot/balance/policy.npz
  # sixth round (the pendubot's rule): velocities from the positions, 0.592 against 0.547 (none; blend 0.2 / 0.5:
  # 0.562 / 0.559; the two-point quotient, a prototype tried once: 0.583; the measurement-noise
  # family 0.39 -> 1.00); rho 6, 8, 12 x R 1.1, 2.0 with it: R 1.1 at rho 8 0.5923 against the deployed 0.5919,
  # within one standard error, so rho 8, R 2.0 stay (robust/validation_trial_4_round6_{1,2}.json)
  velocity_from_positions: 0.0
  # then the handover limit again (rate 0.3, 0.5 x LQR steps 0, 5, 10, 25): 0.3 on the first 5 LQR steps, 0.609
  # against 0.592 (every limited handover 0.606-0.609: the smoother catch lifts the performance runs 0.344 -> 0.369;
  # robust/validation_trial_4_round6_3.json; the pendubot's grid kept its 0.2 x 10, ablation_cost/validation_round6_3.json)
  rate_limit_lqr_steps: 5
  # seventh round: the LQR's lead (the stabiliser sees the state 12 ms ahead, controllers/mcpilco/lead.py). Rule
  # written after a prototype's grids on validation seeds 0 and 1 and before this test: adopt 12 ms on a robot
  # where, on validation seed 2 (unseen) at n 300, n-perf 300, it beats the deployed row by more than one standard
  # error there (0.009): acrobot 0.600 -> 0.614, adopted (delay family 0.56 -> 0.62, performance runs 0.369 ->
  # 0.385); the pendubot's 0.743 -> 0.749 was not (robust/validation_round7_10_lead_seed2.json,
  # ../pendubot/ablation_cost/validation_round7_lead_seed2.json; seed 0 grid 4-16 ms: validation_round7_9_lead.json)
  lqr_lead: 0.012
  # eighth round: the measurement delay identified from the onset of the motion and predicted over on the nominal
  # plant (controllers/mcpilco/delay.py; 25 steps: the spec's 0-40 ms range plus a margin, not from results). Rule
  # written after one look on validation seed 0 (n 100: 0.624 -> 0.655) and before this test: adopt it on a robot
  # where, on validation seed 4 (unseen) at n 300, n-perf 300, it beats the deployed row by more than 0.009:
  # acrobot 0.614 -> 0.648, adopted (delay family 0.587 -> 1.000, every other family unchanged); the pendubot's
  # 0.758 -> 0.761 was not (robust/validation_round8_delay_seed4.json,
  # ../pendubot/ablation_cost/validation_round8_delay_seed4.json)
  delay_compensation: 25
  # nineteenth round: the shipped deployment from one run within the budget, balancing by itself. Rule written
  # before the grid (trained_policies/README.md): the four budget retrains (pipeline_seed{0..3}/) x
  # balance_head_level {null, 4, 8, 16} on validation seed 0; per retrain the highest policy-only success within
  # 0.009 of its best avg with the LQR; of those with >= 50 %, the highest avg with the LQR; adopted if on seed 12
  # (unseen) it balances alone in >= 50 % of the performance runs with an avg >= 0.60 with the LQR. Chosen:
  # pipeline_seed3/ at level 4 (seed 0: 0.638 with the LQR, policy-only 62 %; without the head 0.639, 3 %); seed 12:
  # 0.633, 55 %: adopted (pipeline_seed{0..3}/validation_round19_seed0.json, pipeline_seed3/validation_round19_seed12.json)
  policy: trained_policies/acrobot/pipeline_seed3/robust/trials/trial_4.npz
  recovery_policy: trained_policies/acrobot/pipeline_seed3/head/trials/trial_0.npz
  balance_head_level: 4.0
types:                       # the type of every option, null defaults included (checked for --set KEY=VALUE)
  variant: str
  policy: path
  u_max: float
  hold_steps: int
  hold_mode: zoh|ramp
  use_lqr: bool
  rho: float
  rho_factor: float
  switch_back_distance: float
  rate_limit: float
  rate_limit_lqr_steps: int
  switch_back_rho_factor: float
  recovery_policy: path
  recovery_after: float
  recovery_brake_energy: float
  brake_torque: float
  brake_head_gate: float
  velocity_from_positions: float
  lqr_Q: floats
  lqr_R: floats
  lqr_lead: float
  delay_compensation: int
  balance_head_level: float
