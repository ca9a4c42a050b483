# A seven-joint arm (shoulder pan, lift, upper-arm roll, elbow, forearm roll, wrist flex, wrist roll)
# whose fingertip follows a target point. The MJCF is Gymnasium's pusher.xml (Gymnasium 1.4.0,
# MIT license), used as it ships: Euler at 10 ms, no gravity, seven motors with ctrlrange [-2, 2].
# Its puck and goal marker sit on slide joints (nv = 11); nothing here moves them.
mjcf: package://gymnasium/envs/mujoco/assets/pusher.xml
sensors:
  fingertip: {framepos: tips_arm}       # the arm's tip, as a MuJoCo framepos sensor
goal: {qpos: [0, 0, 0, -0.6, 0, -0.6, 0,  0, 0, 0, 0]}
start: {qpos: [0.3, 0.2, 0.0, -1.0, 0.0, -0.4, 0.0,  0, 0, 0, 0]}
horizon: 25
control_period: 0.04
weights:
  qpos: 0.01
  qvel: 0.05
  ctrl: 0.01
residuals:
  - {sensor: fingertip, weight: 200.0, target: [0.75, -0.1, -0.2]}
success: {residual: 0.01, hold_s: 1.0}
duration: 3.0
path_site: tips_arm
# Forward differences and one recycled step per solve (the last solve's derivatives, shifted): most
# solves linearize nothing. A solve stops after the iteration that would overrun 25 ms of the 40 ms
# period (its first iteration always runs): the reach's first solves take 5-7 iterations.
mpc: {fd_scheme: forward, recycle_every: 1, recycle_steps: 2, time_budget_ms: 25}
