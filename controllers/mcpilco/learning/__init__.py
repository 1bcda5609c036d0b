"""MC-PILCO's learning layer (above scoring: it may simulate and score): the learning loop, its particle rollouts and
policy optimisation, the validation runs that choose among trained policies and deployment options, and the
pipeline that trains every policy file of a deployment."""
