# The balance head of `train --balance-head` (controllers/mcpilco/policy/sum_of_gaussians.py): a gated linear feedback about the top,
# a = (1 - g) a_rbf + g k.e with g = exp(-1/2 sum (e_i / sigma_i)^2), e = [wrap(q1 - pi), wrap(q2), q1', q2'].
# The gain k and the widths sigma are policy parameters, trained by the particle rollouts.
#
# Initial gain: the discrete-time LQR of the learnt model's 20 ms step at the top (loop.model_lqr_gain) with
# lqr.yml's Q and the R below. (A first run from gain 0, both robots, did not learn to balance: the gains stayed
# small, |k| < 8, and the gates widened; trained_policies/README.md, "Balance head".)
# R and sigma: chosen on the validation runs' policy-only rows (use_lqr: false), the pendubot's recovery policy
# with such a head (prior-mean model's LQR), R 0.11, 1.1, 3.0 x sigma (0.3, 0.3, 2, 2), (0.5, 0.5, 3, 3): R 3.0
# with sigma 0.5 gave the highest policy-only validation avg (0.215; the plain policy 0.062) and 0.736 with the
# LQR (the plain 0.737). Grids: trained_policies/<robot>/balance_grid/validation_init_grid.json.
sigma: [0.5, 0.5, 3.0, 3.0]   # rad, rad, rad/s, rad/s
init_lqr:
  Q: [0.97, 0.93, 0.39, 0.26]
  R: 3.0
freeze_rbf: true              # train only the head: the swing-up part (the sum of Gaussians) stays the initial policy's
# and only its gain: a run that trained the widths too (pendubot, from the R 3.0 gain) raised the particle cost
# from 96 to 133 within 150 steps while widening the gates, as the run from gain 0 had; so the widths stay those
# chosen on the validation runs. The in-model check at the end compares the trials' policies with the head's
# initial policy (trial 0), so the optimisation is kept only where the learnt model says it helped.
freeze_widths: true
# head_budget.yml (this file's copy): 1 trial of 20 steps, for the head's initial policy (trials/trial_0.npz) in
# about 80 s and 9 s of interaction: the budget deployment of trained_policies/README.md ("Sixth round"), shipped on the pendubot since the twelfth round
# (trained_policies/pendubot/pipeline_seed0_starts12/head/trials/trial_0.npz).
# head.yml's run: 2 trials of 400 optimisation steps (train.yml's robust variant: 4 x 250), so that a head trained on the
# pendubot's recovery policy (global/policy.npz, 48 s of interaction) stays within 60 s in total: 3 s exploration +
# 3 s run of the initial policy + 2 x 3 s trials = 12 s.
n_trials: 1
steps: 20
