# Published real-robot results (benchmark.md E.6, IROS 2024 final, real hardware): MEASURED ON THE ROBOT, not in
# simulation; shown beside our hardware-like stage (hw) for orientation only. Score: the real-hardware RealAI
# formula (normalisations 20 / 60 / 100 / 4 / 400, pi inside tanh); 10 experiments each with 4 pulses
# (2 per joint, sigma 0.05-0.1 s, 0.2-0.5 Nm); successes out of 10, best and mean score.
source: real_ai_gym_leaderboard, leaderboards/iros2024 (real hardware)
measured_on: real robot
pendubot:
  ar_eapo: {successes: 10, experiments: 10, best: 0.711, mean: 0.646}
  mcpilco: {successes: 10, experiments: 10, best: 0.691, mean: 0.644}
  history_sac: {successes: 7, experiments: 10, best: 0.509, mean: 0.343}
  evolsac: {successes: 2, experiments: 10, best: 0.351, mean: 0.068}
acrobot:
  ar_eapo: {successes: 8, experiments: 10, best: 0.594, mean: 0.343}
  mcpilco: {successes: 10, experiments: 10, best: 0.486, mean: 0.359}
  history_sac: {successes: 1, experiments: 10, best: 0.274, mean: 0.027}
