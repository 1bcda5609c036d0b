"""MC-PILCO (Monte-Carlo PILCO) for the pendubot and acrobot: GP speed-integration model (``model``, ``gp``),
sum-of-Gaussians policy (``policy``), particle policy optimisation (``particles``), the learning loop on the
project's simulator (``loop``), the training command (``train``), policy files (``io``) and deployment with the
LQR (``deploy``, registry name ``mcpilco``)."""
