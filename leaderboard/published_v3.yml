# Published stage-v3 results (AI Olympics ICRA 2025 simulation stage; stages.md V3.4, benchmark.md E.7): reference
# rows only, never presented as ours. score = uptime / 60 s of one unseeded 60 s run each (the spread over random
# resets is unknown), with the reference's passive-joint handling (the controller's passive torque applied: our
# stage field v3.controller_passive_limit = 6).
source: real_ai_gym_leaderboard, simulation_v3 (ICRA 2025)
controller_passive_limit: 6.0
pendubot:
  vimppi: {score: 0.799}
  ar_eapo: {score: 0.759}
  acados_mpc: {score: 0.726}
  mcpilco: {score: 0.509}
  prx_analytical: {score: 0.240}
acrobot:
  ar_eapo: {score: 0.658}
  vimppi: {score: 0.648}
  acados_mpc: {score: 0.630}
  mcpilco: {score: 0.307}
  prx: {score: 0.117}
