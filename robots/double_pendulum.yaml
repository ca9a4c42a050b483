# A cart with two poles on hinges, one motor on the cart: balanced upright (an unstable equilibrium).
# The MJCF is Gymnasium's inverted_double_pendulum.xml (Gymnasium 1.4.0, MIT license), used as it ships:
# RK4 at 10 ms, the slider's ctrlrange [-1, 1] with gear 500.
mjcf: package://gymnasium/envs/mujoco/assets/inverted_double_pendulum.xml
goal: {qpos: [0.0, 0.0, 0.0]}
start: {qpos: [0.0, 0.12, -0.08]}
horizon: 40
control_period: 0.01
weights:
  qpos: {slider: 1.0, hinge: 20.0, hinge2: 20.0}
  qvel: 0.1
  ctrl: 0.05
success: {state_error: 0.05, hold_s: 1.0}
duration: 5.0
path_site: tip
# Forward differences halve the linearization; each solve starts with one step on the last solve's
# derivatives (recycling), so most solves linearize nothing.
mpc: {fd_scheme: forward, recycle_every: 1, recycle_steps: 2}
