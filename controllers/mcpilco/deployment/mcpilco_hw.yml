# MC-PILCO trained through the robot on stage hw (registry name mcpilco_hw): the output of
#   python -m controllers.mcpilco.train --robot R --stage hw --seed 0 --out runs/hw_R
# (22.5 s of robot time counted by simulator.robot.Robot, the recipe 'hw' (v4) of learning/recipes.yml, the same for
# both robots): the kept policy, the LQR of the learnt GP model on both motors (the passive one within 0.5 Nm) and its
# switch level, as the run's deployment.yml wrote them. Records: docs/notebook/mcpilco/records/<robot>/hw_robot_seed0/;
# how the recipe was chosen (on validation plants): docs/learning.md. Options: controllers/mcpilco/deployment/options.py.
pendubot:
  policy: trained_policies/pendubot/mcpilco_hw/policy.npz
  u_max: 3.0
  hold_mode: "zoh"
  stabiliser_K: [7.9216521426441835, 4.925904911395872, 1.9368457674360056, 0.7634282630314881, 2.2008702728606098, 3.522029675572929, 0.4740338427123323, 0.6841085101666219]
  stabiliser_S: [71.66501030324117, 28.175440608515366, 7.62636267341616, 3.554792799729011, 28.175440608515366, 47.64518595878776, 5.212893703198549, 2.914172188656247, 7.62636267341616, 5.212893703198549, 2.1393610248721746, 0.8401352702795347, 3.554792799729011, 2.914172188656247, 0.8401352702795347, 0.6948219052400229]
  stabiliser_limit: [6.0, 0.5]
  rho: 8.0
  rho_factor: 1.0
  use_lqr: true
acrobot:
  policy: trained_policies/acrobot/mcpilco_hw/policy.npz
  u_max: 3.0
  hold_mode: "zoh"
  stabiliser_K: [7.162975089778245, -1.3274826373304005, 1.948695248380266, 0.6500777991553531, 3.0433264073552326, 0.7330237027910983, 0.8179048303312886, 0.8630794524094475]
  stabiliser_S: [74.54613503848411, -8.961190254137884, 9.185858409903396, 4.22336755013777, -8.961190254137884, 29.425533886296538, -0.8782364733283177, -0.03776607594614405, 9.185858409903396, -0.8782364733283177, 2.7747018705368287, 1.1608809798867894, 4.22336755013777, -0.03776607594614405, 1.1608809798867894, 0.8666932645917559]
  stabiliser_limit: [0.5, 6.0]
  rho: 1.0
  rho_factor: 1.0
  use_lqr: true
