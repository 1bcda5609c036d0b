# Ablation of one cost term: cost_only.yml with the velocity weight 0 (the other terms as there). Used with
# python -m controllers.mcpilco.train --robot pendubot --variant robust --seed 0 --randomise <this>.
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
  top: 0.0
  top_sigma:
  - 0.15
  - 0.15
  - 0.6
  - 0.6
  along: 0.0
  along_sigma:
  - 0.05
  - 0.05
  - 0.2
  - 0.2
cost:
  velocity: 0.0
  torque: 1.0
  torque_change: 0.2
  energy: 0.3
