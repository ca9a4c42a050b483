# Quadrotor with MuJoCo finite-difference derivatives: read after config/quadrotor.yaml when
# `quattro launch quadrotor -p derivatives:=mujoco` (or pass it as a second --params-file).
# There the linearization is the expensive part and iLQR-TF, which linearizes one step of 50,
# is the faster solver (BENCHMARKS.md, "iLQR-TF with MuJoCo derivatives").
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr_tf
    model_path: models/quadrotor_small       # half the inference time of the paper config
    tf_refresh_every: 5                      # without it the closed-loop cost is up to 2% worse
    tf_refresh_iterations: 1                 # a partial refresh: 1 exact iteration, then predicted
