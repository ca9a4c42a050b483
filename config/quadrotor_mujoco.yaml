# Quadrotor with MuJoCo finite-difference derivatives: read after config/quadrotor.yaml when
# `quattro launch quadrotor -p derivatives:=mujoco` (or pass it as a second --params-file).
# There the linearization is the expensive part, and consecutive MPC problems differ little:
# iLQR-TF that begins every solve with the last solve's derivatives, shifted (recycle_every: 1),
# and checks a predicted stop on the derivatives at hand (tf_confirm) is the fastest solver here
# offline (about 1.25x exact iLQR with the same recycling at hover, 2.5x on the figure-eight, at
# the same closed-loop cost) and held the 50 Hz period on both middlewares (BENCHMARKS.md,
# "iLQR-TF with MuJoCo derivatives"). `-p solver:=ilqr` runs exact iLQR with the same recycling.
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr_tf
    recycle_every: 1
    model_path: models/quadrotor_small       # half the paper config's inference time, as good in closed loop
    tf_refresh_every: 0                      # recycling pulls the plan back instead
    tf_confirm: true                         # a predicted stop is checked on the derivatives at hand
