# Quadrotor with MuJoCo finite-difference derivatives: read after config/quadrotor.yaml when
# `quattro launch quadrotor -p derivatives:=mujoco` (or pass it as a second --params-file).
# There the linearization is the expensive part, and consecutive MPC problems differ little. Exact
# iLQR that begins every solve with the last solve's derivatives, shifted (recycle_every: 1), takes
# up to 3 steps on them before it linearizes (recycle_steps: 3), and linearizes by forward
# differences (fd_scheme: forward, half the steps of centred ones) is the best solver measured here:
# offline at hover about 10x plain exact iLQR, level with iLQR-TF with the same levers, at exact
# iLQR's cost (iLQR-TF +0.95 %); in realtime on the figure-eight it tracked at 0.017-0.031 m with
# fewer late solves than iLQR-TF (BENCHMARKS.md, "Forward differences and chord steps").
# `-p solver:=ilqr_tf` runs iLQR-TF with the same levers and the settings below.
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
