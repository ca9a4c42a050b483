# Cart-pole with MuJoCo finite-difference derivatives: read after config/cartpole.yaml when
# `quattro launch cartpole -p derivatives:=mujoco`. Exact iLQR that begins every solve with the
# last solve's derivatives, shifted (recycle_every: 1), is about 5x faster per iteration than
# plain exact iLQR at the same closed-loop cost. iLQR-TF with the same recycling and tf_confirm
# (`-p solver:=ilqr_tf`) comes within 0.93-0.95x of it offline: at hover almost every solve is
# the one recycled step, and the model's inference costs about what the 30-step linearization it
# saves does. In the realtime graph both held the 100 Hz period in most runs; exact iLQR missed
# 1.1 % of them in two runs of five (BENCHMARKS.md, "iLQR-TF with MuJoCo derivatives").
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr
    recycle_every: 1
    tf_refresh_every: 0                      # iLQR-TF: recycling pulls the plan back instead
    tf_confirm: true                         # iLQR-TF: a predicted stop is checked on the derivatives at hand
