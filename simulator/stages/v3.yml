# Stage v3 of the AI Olympics double pendulum (ICRA 2025 simulation stage, stages.md V3): can the controller
# swing up from anywhere, again and again? 60 s runs; n_resets times a PID with gravity compensation drives both
# joints towards a random pose for reset_length s; the score is the time spent up / t_final.
# One data file defines the whole stage: copy it, change it and give its path.
name: v3
kind: v3
description: AI Olympics ICRA 2025 simulation stage v3 (global policy test, score = uptime / 60 s)
model: design_C.1_model_1.0          # file in simulator/data; model 1.1 = the v2 nominal plant
overrides: {Ir: 0.0, b1: 0.0, b2: 0.0, cf1: 0.0, cf2: 0.0}
robots:                              # the scoring model ("mpar") and the torque limits the controllers are built with
  pendubot: {tl1: 6.0, tl2: 0.0}
  acrobot: {tl1: 0.0, tl2: 6.0}
integrator: rk4
dt: 0.002
t0: 0.0
t_final: 60.0
x0: [0.0, 0.0, 0.0, 0.0]
goal: [3.141592653589793, 0.0, 0.0, 0.0]

v3:
  plant_torque_limit: [6.0, 6.0]     # the simulated plant: both joints driven (needed by the resets)
  # the passive-joint torque limit of the controller under test: 0 (ours: the robot is underactuated, only the
  # resets drive that joint) or 6 (reference-compatible: the reference applies whatever the controller returns)
  controller_passive_limit: 0.0
  n_resets: 15
  reset_length: 0.2                  # s: the reset ends at the first call where its timer exceeds this
  reset_jitter: 1.0                  # s: reset times linspace(T/(n+1), T - T/(n+1), n) + jitter (2 U[0,1) - 1)
  n_targets_factor: 10               # targets drawn: uniform(0, 2 pi, (factor n + 1, 4)) - pi, velocities x 0
  pid:                               # the reference's PointPIDController, with its quirks
    kp: 10.0
    ki: 0.1
    kd: 1.0
    dt: 0.001                        # its default, although the simulator steps 0.002 s (I x 1/2, D x 2)
    torque_limit: [6.0, 6.0]
    gravity_compensation: true       # u += -G(q) while resetting
  repetitions: 10                    # default K: each (seed, repetition) its own stream
  height_fraction: 0.9               # up: end-effector height > 0.9 (l1 + l2)
  swingup_deadtime: 1.0              # s: a swing-up counts when it comes at least this long after the last counted one
