# Written by sim_bridge/chain_mjcf.py: a 8-link chain swings from hanging down to an arc
# (every hinge at 1.2/8 rad) and holds it. Exact iLQR linearizes every solve (forward
# differences: 16 + 8 perturbed plan steps per plan step); `quattro bench chain` adds chord
# steps and iLQR-TF.
mjcf: chain_8.xml
goal: {qpos: [0.15, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15]}
start: {qpos: [0, 0, 0, 0, 0, 0, 0, 0]}
horizon: 25
plan_step: 0.02
control_period: 0.02
weights:
  qpos: 1.0
  qvel: 0.1
  ctrl: 0.01
success: {state_error: 0.05, hold_s: 1.0}
duration: 3
path_site: tip
mpc: {fd_scheme: forward}
