# Cart-pole with MuJoCo finite-difference derivatives: read after config/cartpole.yaml when
# `quattro launch cartpole -p derivatives:=mujoco`. The periodic exact refresh does not pay here
# (closed-loop cost 1.0001x of exact without it, 1.34x faster per iteration against 1.20x with it:
# BENCHMARKS.md, "iLQR-TF with MuJoCo derivatives").
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr_tf
    tf_refresh_every: 0
