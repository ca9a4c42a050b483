# A four-legged robot with a free-floating base and foot contacts, brought back to a standing pose.
# The MJCF is Gymnasium's ant.xml (Gymnasium 1.4.0, MIT license), used as it ships: RK4 at 10 ms,
# eight hip and ankle motors with ctrlrange [-1, 1] and gear 150.
mjcf: package://gymnasium/envs/mujoco/assets/ant.xml
# The pose the ant settles into with its ankles at about 57 degrees, body level at z = 0.573 m.
goal:
  qpos: [0, 0, 0.5733, 1, 0, 0, 0,  0, 0.9923, 0, -0.9923, 0, -0.9923, 0, 0.9923]
# Dropped from 5 cm higher, shifted, turned 0.2 rad about z, legs off their stance.
start:
  qpos: [0.05, -0.05, 0.62, 0.995, 0.0, 0.0, 0.0998,  0.2, 0.8, -0.2, -0.8, 0.2, -1.1, -0.2, 1.1]
# The MPC plans 0.3 s ahead in 20 ms steps of MuJoCo's implicitfast integrator (one evaluation per step
# against RK4's four, and mjd_transitionFD's own differences): a quarter of the linearization, and the
# plant stays the MJCF's RK4 at 10 ms. At 20 ms per period this is what fits in real time on 2 cores.
horizon: 15
plan_step: 0.02
plan_integrator: implicitfast
control_period: 0.02
weights:
  qpos: {root: [5, 5, 10, 10, 10, 10], hip_1: 1, ankle_1: 1, hip_2: 1, ankle_2: 1, hip_3: 1, ankle_3: 1,
         hip_4: 1, ankle_4: 1}
  qvel: 0.05
  ctrl: 0.1
success: {state_error: 0.1, hold_s: 1.0}
duration: 4.0
path_site: torso
# One iteration per solve (a real-time iteration): every other solve on the last solve's derivatives,
# shifted, the others on a fresh forward-difference linearization.
mpc: {fd_scheme: forward, max_iterations: 1, recycle_every: 2, threads: 2}
