# Stage v2 of the AI Olympics / RealAIGym double pendulum (IROS 2024 simulation stage).
# One data file defines the whole stage: copy it, change it and give its path (--stage my_stage.yml).
# Other stages are files beside this one (loaded by name): v3.yml, hw.yml.
name: v2
kind: v2                             # v2: performance + robustness sweeps; v3: global-policy resets; hw: hardware-like
description: AI Olympics IROS 2024 simulation stage (RealAI score v2, robustness v2)
model: design_C.1_model_1.0          # file in simulator/data
overrides: {Ir: 0.0, b1: 0.0, b2: 0.0, cf1: 0.0, cf2: 0.0}
robots:
  pendubot: {tl1: 6.0, tl2: 0.0}
  acrobot: {tl1: 0.0, tl2: 6.0}
integrator: rk4
dt: 0.002
t0: 0.0
t_final: 10.0
x0: [0.0, 0.0, 0.0, 0.0]
goal: [3.141592653589793, 0.0, 0.0, 0.0]

performance:
  height_fraction: 0.9               # end effector above 0.9 (l1 + l2) counts as up
  score_version: v2                  # S = success [1 - mean_i tanh(pi w_i c_i / n_i)]
  weights: {swingup_time: 1.0, energy: 1.0, torque_cost: 1.0, torque_smoothness: 1.0, velocity_cost: 1.0,
            max_torque: 0.0, integrated_torque: 0.0}
  normalisations: {swingup_time: 20.0, energy: 60.0, torque_cost: 20.0, torque_smoothness: 0.1,
                   velocity_cost: 400.0, max_torque: 1.0, integrated_torque: 1.0}

robustness:
  success_epsilon: [0.35, 0.35, 1.0, 1.0]   # final state only, angles wrapped to the top, strict
  cost: {Q: [1.0, 1.0, 0.01, 0.01], R: [1.0, 1.0], Qf: [100.0, 100.0, 10.0, 10.0]}   # free cost, plots only
  noise_success_fraction: 0.5        # a noise level counts when more than this fraction of its repetitions succeed
  model:
    n_values: 21
    # kind: linspace -> linspace(lo, hi, n); relative -> get_par_list(nominal, lo, hi, n)
    parameters:
      - {name: Ir, kind: linspace, lo: 0.0, hi: 1.0e-4}
      - {name: m1r1, kind: relative, lo: 0.75, hi: 1.25}
      - {name: I1, kind: relative, lo: 0.75, hi: 1.25}
      - {name: b1, kind: linspace, lo: -0.1, hi: 0.1}
      - {name: cf1, kind: linspace, lo: -0.2, hi: 0.2}
      - {name: m2r2, kind: relative, lo: 0.75, hi: 1.25}
      - {name: m2, kind: relative, lo: 0.75, hi: 1.25}
      - {name: I2, kind: relative, lo: 0.75, hi: 1.25}
      - {name: b2, kind: linspace, lo: -0.1, hi: 0.1}
      - {name: cf2, kind: linspace, lo: -0.2, hi: 0.2}
  measurement_noise: {mode: vel, lo: 0.0, hi: 0.5, n: 21, repetitions: 10}
  torque_noise: {lo: 0.0, hi: 1.1, n: 21, repetitions: 10}
  responsiveness: {lo: 0.1, hi: 2.0, n: 21}
  delay: {mode: posvel, lo: 0.0, hi: 0.04, n: 21}
  perturbation: {n_profiles: 50, n_per_joint: 3, min_t_dist: 1.0, sigma: [0.05, 0.1], amplitude: [0.5, 5.0],
                 passive_joint_effect: false}
