"""MC-PILCO's policy: the sum of Gaussians with the angles as cos / sin, optionally with a gated linear balance head
(:mod:`.sum_of_gaussians`, a torch form for training and a numpy form for deployment), its compiled pieces
(:mod:`.kernels`) and the policy files (:mod:`.files`: npz + json, no pickle)."""
