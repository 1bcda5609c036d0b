# A balance head on the *main* policy, trained with it (train --variant robust --balance-head THIS): the swing-up
# part (the sum of Gaussians) is optimised by the particle rollouts with the head in the loop, so that it learns to
# arrive where the head holds; the head itself stays fixed. Gain: the discrete-time LQR of the prior-mean model's
# 20 ms step at the top (the plant's equations, no GP: the learnt model's top linearisation varied from k1 = 16 to
# 140 between retrains, trained_policies/README.md "Eleventh round"); Q as lqr.yml's, R and the widths as
# head_acrobot.yml's (chosen there on the validation grid).
sigma: [0.3, 0.3, 2.0, 2.0]
init_lqr:
  Q: [0.97, 0.93, 0.39, 0.26]
  R: 1.1
  model: prior
freeze_rbf: false
freeze_widths: true
freeze_gain: true
