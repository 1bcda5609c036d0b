# The hw recipe's particle distribution: robust.yml's families, ranges and start states without the score-following
# cost terms. Why: docs/notebook/mcpilco/training.md.
params:                      # plant parameters in the prior mean (the GP residual stays the one learnt on real data)
  enabled: true
  probability: 0.05          # per parameter: varied with this probability, nominal otherwise (several at once)
  relative:                  # factor x nominal, uniform in [lo, hi]; m1r1 via r1, m2r2 via r2 (m2 keeps r2)
    m1r1: [0.7, 1.3]
    I1: [0.7, 1.3]
    m2r2: [0.7, 1.3]
    m2: [0.7, 1.3]
    I2: [0.7, 1.3]
  absolute:                  # value, uniform in [lo, hi]
    Ir: [0.0, 1.2e-4]
    b1: [-0.12, 0.12]
    cf1: [-0.24, 0.24]
    b2: [-0.12, 0.12]
    cf2: [-0.24, 0.24]
velocity_noise:              # on the policy's input velocities, one draw per policy call (exact at 50 Hz)
  enabled: true
  probability: 0.08
  sigma: [0.0, 0.55]         # rad/s, per particle uniform
torque_noise:                # on the applied torque every 2 ms (the torque channel is sub-stepped at 2 ms)
  enabled: true
  probability: 0.08
  sigma: [0.0, 1.2]          # Nm
responsiveness:              # applied = last + k (commanded - last) every 2 ms
  enabled: true
  probability: 0.08
  k: [0.1, 2.0]
delay:                       # the policy sees the particle state this long ago (linear interpolation of 20 ms steps)
  enabled: true
  probability: 0.08
  seconds: [0.0, 0.04]       # at most 2 particle steps
pulses:                      # one gaussian torque pulse on the actuated joint (B.6 widths and amplitudes)
  enabled: true
  probability: 0.05
  amplitude: [0.5, 5.0]      # Nm, random sign
  sigma: [0.05, 0.10]        # s
  centre: [0.3, 1.0]         # fraction of the horizon where the pulse centre is drawn (uniform)
starts:                      # start states of the particles (fractions; the rest hang, x0 ~ N(0, x0_var I))
  top: 0.1                  # goal + N(0, diag(top_sigma^2))
  top_sigma: [0.15, 0.15, 0.6, 0.6]
  along: 0.1                # states of the last real trial (50 Hz samples, uniform) + N(0, diag(along_sigma^2))
  along_sigma: [0.05, 0.05, 0.2, 0.2]
cost:                        # off (see the top of this file)
  velocity: 0.0
  torque: 0.0
  torque_change: 0.0
  energy: 0.0
