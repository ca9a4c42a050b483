# The shipped quadrotor (quattro_ros/systems/quadrotor.py) as a task robot: its MJCF through the generic
# path, with the built-in system's weights (the regression check of `quattro bench generic`).
# The chart state is [p, rotation vector from the goal's orientation, v (world), w (body)]; the built-in's
# is [p, v, roll pitch yaw, w]. Its Euler-angle weights sit on the rotation vector, which agrees with
# them to first order about hover. The MJCF steps 1 ms; the MPC plans at 10 ms (plan_step) like the
# built-in's dt, 50 steps, a solve every 20 ms. The goal's ctrl is mj_inverse's holding control:
# the hover thrust m g / 4 on each rotor.
mjcf: ../sim_bridge/assets/quadrotor.xml
goal: {qpos: [0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0]}
start: {qpos: [0.2, -0.2, 0.3, 0.985927925389, 0.056815657167, -0.041896737825, 0.15153471681]}   # roll 0.1, pitch -0.1, yaw 0.3
horizon: 50
plan_step: 0.01
control_period: 0.02
prompt_len: 1
weights:
  qpos: {root: [10.0, 10.0, 50.0, 10.0, 10.0, 50.0]}
  qvel: {root: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]}
  ctrl: 0.01
  terminal: lqr
blend: {eps_low: 0.05, eps_high: 1.0}
success: {state_error: 0.05, hold_s: 1.0}
duration: 10.0
path_site: imu
