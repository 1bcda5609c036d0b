# The training pipeline of `python -m controllers.mcpilco.learning.pipeline --robot R` (controllers/mcpilco/learning/pipeline.py):
# every policy file a deployment of `mcpilco` (deploy.yml) needs, trained from nothing by one command. Each step is a
# `python -m controllers.mcpilco.train` run with these arguments ({seed}: the pipeline's --seed, {out}: its --out
# folder; every step writes {out}/<step>/); a step starts when the steps it comes `after` have finished, and up to
# --jobs steps run at once (each is single-threaded).
#
# deploy: the deploy.yml options that the pipeline's files replace. `file` names a file of a step's folder;
# `choose: validation` takes the step's trial (trials/trial_k.npz, k >= 1) with the highest validation avg
# (controllers.mcpilco.learning.validate's runs: seed 0, n 100, n-perf 100, perf-spread 0.01) under deploy.yml's deployment
# with the other replaced options: the rule by which the shipped acrobot policy was chosen.
acrobot:
  # The shipped acrobot deployment's chain (trained_policies/README.md): report -> robust (main policy), and
  # report -> global (stage v3) -> balance head (recovery policy: the head's initial policy, trial 0).
  steps:
    report:
      args: [--robot, acrobot, --variant, report, --seed, "{seed}"]
    robust:
      after: [report]
      args: [--robot, acrobot, --variant, robust, --seed, "{seed}", --init, "{out}/report/policy.npz"]
    global:
      after: [report]
      args: [--robot, acrobot, --stage, v3, --seed, "{seed}", --init, "{out}/report/policy.npz"]
    head:
      after: [global]
      args: [--robot, acrobot, --variant, robust, --seed, "{seed}", --init, "{out}/global/policy.npz",
             --randomise, starts_top.yml, --horizon, "150",
             --balance-head, controllers/mcpilco/learning/heads/acrobot_budget.yml]
  deploy:
    recovery_policy: {step: head, file: trials/trial_0.npz}
    policy: {step: robust, choose: validation}
pendubot:
  # One global run: the "budget deployment" of trained_policies/README.md (sixth round). Its seed-0 run
  # (trained_policies/pendubot/pipeline_seed0_starts12/) is the shipped pendubot deployment since the twelfth round;
  # the one shipped before took its recovery policy from a chain of three global runs (27 s of interaction), which
  # with the report (21 s), the main policy (18 s) and the head (9 s) is over 60 s.
  steps:
    report:
      # 12 in-model starts instead of train.yml's 4 (compute, no interaction): in the report runs' logs only 1 start
      # in 12 found the swing-up (the shipped run's 4th; none of seeds 0 and 1 here); with 12 starts both seeds
      # found it (trained_policies/README.md, "Ninth round")
      args: [--robot, pendubot, --variant, report, --seed, "{seed}", --n-starts, "12"]
    main:
      after: [report]
      args: [--robot, pendubot, --variant, robust, --seed, "{seed}", --init, "{out}/report/policy.npz",
             --randomise, cost_only.yml]
    global:
      after: [report]
      args: [--robot, pendubot, --stage, v3, --seed, "{seed}", --init, "{out}/report/policy.npz"]
    head:
      after: [global]
      args: [--robot, pendubot, --variant, robust, --seed, "{seed}", --init, "{out}/global/policy.npz",
             --randomise, starts_top.yml, --horizon, "150", --hold-mode, ramp,
             --balance-head, controllers/mcpilco/learning/heads/budget.yml]
  deploy:
    recovery_policy: {step: head, file: trials/trial_0.npz}
    policy: {step: main, file: policy.npz}
