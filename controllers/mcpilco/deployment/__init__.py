"""MC-PILCO at deployment, what runs on the plant: the policy behind its 50 Hz hold (:mod:`.hold`), the energy brake
(:mod:`.brake`), the switch to the LQR designed on the nominal model and the rate limit in two compiled calls per step
(:mod:`.fused`, :mod:`.kernels`), the LQR's lead (:mod:`.lead`), the delay compensation (:mod:`.delay`), assembled
from a deployment's options by :mod:`.deploy`. The registered deployments (``mcpilco``, ``mcpilco_report``,
``mcpilco_hw``, ``mcpilco_global``) are one YAML of options each beside these modules."""
