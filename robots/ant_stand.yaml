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
horizon: 30
control_period: 0.02
weights:
  qpos: {root: [5, 5, 10, 10, 10, 10], hip_1: 1, ankle_1: 1, hip_2: 1, ankle_2: 1, hip_3: 1, ankle_3: 1,
         hip_4: 1, ankle_4: 1}
  qvel: 0.05
  ctrl: 0.1
success: {state_error: 0.1, hold_s: 1.0}
duration: 4.0
path_site: torso
# Each solve starts with up to two steps on the last solve's derivatives (shifted): at the stance most
# solves linearize nothing. Centred differences: forward ones through the foot contacts cost more
# iterations than they save.
mpc: {recycle_every: 1, recycle_steps: 2}
