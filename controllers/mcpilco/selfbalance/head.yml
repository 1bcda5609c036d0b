# The balance head of `train --balance-head` (controllers/mcpilco/policy.py): a gated linear feedback about the top,
# a = (1 - g) a_rbf + g k.e with g = exp(-1/2 sum (e_i / sigma_i)^2), e = [wrap(q1 - pi), wrap(q2), q1', q2'].
# The gain k starts at 0 and is learnt by the particle rollouts; the widths start here and are learnt too.
# sigma: chosen before training from a check that a gated feedback of this width can hold the nominal swing-up's
# arrival at 1.5 Nm and 50 Hz on both robots (a feedback of LQR gains in such a gate did; 0.3 rad failed on the
# acrobot with some gains, 0.5 rad held with all tried) -- not from scoring results.
sigma: [0.5, 0.5, 3.0, 3.0]   # rad, rad, rad/s, rad/s
freeze_rbf: true              # train only the head: the swing-up part (the sum of Gaussians) stays the initial policy's
# The run: 2 trials of 400 optimisation steps (train.yml's robust variant: 4 x 250), so that a head trained on the
# pendubot's recovery policy (global/policy.npz, 48 s of interaction) stays within 60 s in total: 3 s exploration +
# 3 s run of the initial policy + 2 x 3 s trials = 12 s.
n_trials: 2
steps: 400
