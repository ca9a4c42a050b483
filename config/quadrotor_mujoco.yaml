# Quadrotor with MuJoCo finite-difference derivatives: read after config/quadrotor.yaml when
# `quattro launch quadrotor -p derivatives:=mujoco` (or pass it as a second --params-file).
# There the linearization is the expensive part, and consecutive MPC problems differ little:
# exact iLQR that begins every solve with the last solve's derivatives, shifted
# (recycle_every: 1), was fast in every realtime graph run, at the same closed-loop cost as
# plain exact iLQR. iLQR-TF with the same recycling (`-p solver:=ilqr_tf`) is faster offline,
# above all on a moving reference such as the figure-eight, but in the graph its solves took
# 3.5x longer on DDS than on rclpy (BENCHMARKS.md, "iLQR-TF with MuJoCo derivatives").
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr
    recycle_every: 1
    model_path: models/quadrotor_small       # for -p solver:=ilqr_tf: half the paper config's inference time
    tf_refresh_every: 0                      # iLQR-TF: recycling pulls the plan back instead
    tf_confirm: true                         # iLQR-TF: a predicted stop is checked on the derivatives at hand
