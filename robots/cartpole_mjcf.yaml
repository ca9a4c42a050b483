# The shipped cart-pole (quattro_ros/systems/cartpole.py) as a task robot: its MJCF through the generic
# path, with the built-in system's weights (the regression check of `quattro bench generic`).
# The chart state is [cart_slider, pole_hinge, their velocities] = the built-in [x, theta, xdot, thetadot]
# (the built-in orders it [x, xdot, theta, thetadot]); the MJCF's RK4 at 10 ms is the built-in dt.
mjcf: ../sim_bridge/assets/cartpole.xml
goal: {qpos: [0.0, 0.0]}
start: {qpos: [0.3, 0.4]}
horizon: 30
control_period: 0.01
prompt_len: 5
weights:
  qpos: {cart_slider: 5.0, pole_hinge: 10.0}
  qvel: {cart_slider: 0.1, pole_hinge: 0.1}
  ctrl: 0.001
  terminal: lqr
blend: {eps_low: 0.05, eps_high: 1.0}
success: {state_error: 0.05, hold_s: 1.0}
duration: 15.0
path_site: pole
