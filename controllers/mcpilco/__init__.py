"""MC-PILCO (Monte-Carlo PILCO) for the pendubot and acrobot, in the order of its pipeline:

* :mod:`.model`: the learnt dynamics (speed-integration model, Gaussian processes);
* :mod:`.policy`: the policy (sum of Gaussians, optional balance head) and its files;
* :mod:`.learning`: the learning loop, validation and the training pipeline (imports scoring);
* :mod:`.deployment`: what runs at deployment (hold, switch to the LQR, brakes, filters) and the registered
  deployments' options;
* :mod:`.train`: the training command, ``python -m controllers.mcpilco.train``.

This package imports nothing itself (docs/mcpilco.md)."""
