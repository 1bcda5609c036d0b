"""iLQR for the double pendulum: compiled dynamics with exact RK4 derivatives (:mod:`.dynamics`), trajectory
optimisation of the swing-up (:mod:`.trajopt`; stored results in ``data/``, read with :mod:`.trajectory_data`,
regenerated with ``python -m controllers.ilqr --robot pendubot|acrobot``) and iLQR MPC + LQR (:mod:`.mpc`,
registry name ``ilqr_mpc``)."""
