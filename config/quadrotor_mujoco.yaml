# Quadrotor with MuJoCo finite-difference derivatives: read after config/quadrotor.yaml when
# `quattro launch quadrotor -p derivatives:=mujoco` (or pass it as a second --params-file).
# There the linearization is the expensive part, and consecutive MPC problems differ little. Exact
# iLQR that begins every solve with the last solve's derivatives, shifted (recycle_every: 1), takes
# up to 3 steps on them before it linearizes (recycle_steps: 3; the second and third only when their
# backward pass expects a decrease worth the stopping test, recycle_check, on by default), and
# linearizes by forward differences (fd_scheme: forward, half the steps of centred ones) is the
# default: offline at hover about 11x plain exact iLQR with a p99 within 2.5x its median, at exact
# iLQR's cost, and in realtime on the figure-eight no late solve in 6 of 6 runs (BENCHMARKS.md,
# "The chord step's check"). iLQR-TF with the same levers ties with it offline; run it with
# `-p solver:=ilqr_tf -p recycle_steps:=2` (with 3 chord steps one start ended +1.3 % in cost).
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr
    recycle_every: 1
    recycle_steps: 3
    fd_scheme: forward
    model_path: models/quadrotor_small       # iLQR-TF: half the paper config's inference time, as good in closed loop
    tf_refresh_every: 0                      # iLQR-TF: recycling pulls the plan back instead
    tf_confirm: true                         # iLQR-TF: a predicted stop is checked on the derivatives at hand
