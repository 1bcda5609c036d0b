# The training pipeline of `python -m controllers.mcpilco.learning.pipeline --robot R` (pipeline.py): every policy
# file of an `mcpilco` deployment, trained from nothing by one command. Each step is a
# `python -m controllers.mcpilco.train` run with these arguments ({seed}: the pipeline's --seed, {out}: its --out
# folder; every step writes {out}/<step>/); a step starts when the steps it comes `after` have finished, and up to
# --jobs steps run at once (each is single-threaded).
#
# deploy: the deployment options (controllers/mcpilco/deployment/mcpilco.yml) the pipeline's files replace. `file`
# names a file of a step's folder; `choose: validation` takes the step's trial (trials/trial_k.npz, k >= 1) with the
# highest validation avg (learning/validate.py's runs: seed 0, n 100, n-perf 100, perf-spread 0.01) under mcpilco's
# deployment with the other replaced options. Why these steps: docs/notebook/mcpilco/training.md.
acrobot:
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
  steps:
    report:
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
