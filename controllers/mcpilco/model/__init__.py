"""MC-PILCO's learnt dynamics: the speed-integration model at the control period (prior mean from the equations of
motion, one sparse GP per joint on the residual velocity change; :mod:`.speed_integration`) and its Gaussian
processes (:mod:`.gp`)."""
