# Self-balancing policy (trained_policies/<robot>/selfbalance/): the cost-only row's particles (every randomisation
# family off, the score-aware cost terms of robust.yml) with many particles started near the top and along the last
# real trial, so that a policy that passes through the top pays for it: 35 % at the goal + N(0, top_sigma^2), 20 % at
# states of the last real trial + N(0, along_sigma^2), the rest hanging. Used with
# python -m controllers.mcpilco.train --variant robust --randomise <this> --horizon 150 (3 s: the particles that
# reach the top at about 1.1 s must stay there for about 2 s).
params:
  enabled: false
  probability: 0.05
  relative:
    m1r1:
    - 0.7
    - 1.3
    I1:
    - 0.7
    - 1.3
    m2r2:
    - 0.7
    - 1.3
    m2:
    - 0.7
    - 1.3
    I2:
    - 0.7
    - 1.3
  absolute:
    Ir:
    - 0.0
    - 0.00012
    b1:
    - -0.12
    - 0.12
    cf1:
    - -0.24
    - 0.24
    b2:
    - -0.12
    - 0.12
    cf2:
    - -0.24
    - 0.24
velocity_noise:
  enabled: false
  probability: 0.08
  sigma:
  - 0.0
  - 0.55
torque_noise:
  enabled: false
  probability: 0.08
  sigma:
  - 0.0
  - 1.2
responsiveness:
  enabled: false
  probability: 0.08
  k:
  - 0.1
  - 2.0
delay:
  enabled: false
  probability: 0.08
  seconds:
  - 0.0
  - 0.04
pulses:
  enabled: false
  probability: 0.05
  amplitude:
  - 0.5
  - 5.0
  sigma:
  - 0.05
  - 0.1
  centre:
  - 0.3
  - 1.0
starts:
  top: 0.35
  top_sigma:
  - 0.15
  - 0.15
  - 0.6
  - 0.6
  along: 0.2
  along_sigma:
  - 0.05
  - 0.05
  - 0.2
  - 0.2
cost:
  velocity: 0.005
  torque: 1.0
  torque_change: 0.2
  energy: 0.3
