# A hardware-like stage (stages.md HW): the identified model of the real robot with friction and motor inertia,
# experiments with torque pulses on both joints (as the robot's two motors apply them), noise and delay, and the
# real-hardware score formula. Every field is our design choice except those marked [fact]. One file defines the
# whole stage: copy it, change it and give its path.
name: hw
kind: hw
description: hardware-like stage (identified plant, 10 experiments with pulses, real-hardware RealAI score)
model: design_C.1_model_1.0          # [fact] the identified model 1.0 with all its terms (Ir, gr, b, cf)
overrides: {}
robots:                              # [fact] the robot's torque limits
  pendubot: {tl1: 6.0, tl2: 0.0}
  acrobot: {tl1: 0.0, tl2: 6.0}
integrator: rk4
dt: 0.002
t0: 0.0
t_final: 10.0
x0: [0.0, 0.0, 0.0, 0.0]
goal: [3.141592653589793, 0.0, 0.0, 0.0]

performance:                         # [fact] real-hardware v2 formula: pi inside tanh, these normalisations
  height_fraction: 0.9
  score_version: v2
  weights: {swingup_time: 1.0, energy: 1.0, torque_cost: 1.0, torque_smoothness: 1.0, velocity_cost: 1.0,
            max_torque: 0.0, integrated_torque: 0.0}
  normalisations: {swingup_time: 20.0, energy: 60.0, torque_cost: 100.0, torque_smoothness: 4.0,
                   velocity_cost: 400.0, max_torque: 1.0, integrated_torque: 1.0}

hw:
  n_experiments: 10                  # [fact] 10 experiments per controller
  # [fact] the controller may drive the passive joint's motor up to 0.5 Nm, as on the robot (benchmark.md E.6: "the
  # passive-joint motor may use 0.5 Nm"; the IROS-2024 MC-PILCO policies command it up to 0.50 Nm, mcpilco.md 3)
  controller_passive_limit: 0.5
  pulses:                            # [fact] the hardware perturbation settings: 4 pulses, 2 per joint
    n_per_joint: 2
    min_t_dist: 1.0
    sigma: [0.05, 0.1]
    amplitude: [0.2, 0.5]
    on_both_joints: true             # both motors apply them (unlike v2's passive-joint pulses)
  measurement_noise: {mode: vel, sigma: 0.05}   # rad/s on both velocities
  delay: {mode: posvel, seconds: 0.004}         # 2 steps
  responsiveness: {k: 1.0}                      # none
  # the plant the controllers are built for (they do not know the robot): the v2 design model
  controller_overrides: {Ir: 0.0, b1: 0.0, b2: 0.0, cf1: 0.0, cf2: 0.0}
