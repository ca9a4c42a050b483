# Cart-pole with MuJoCo finite-difference derivatives: read after config/cartpole.yaml when
# `quattro launch cartpole -p derivatives:=mujoco`. iLQR-TF that begins every solve with the
# last solve's derivatives, shifted (recycle_every: 1), and checks a predicted stop on the
# derivatives at hand (tf_confirm) ties exact iLQR with the same recycling offline (both about
# 5x plain exact iLQR per iteration, at the same closed-loop cost; the model's inference costs
# about what the 30-step linearization it saves does) and held the 100 Hz period on both
# middlewares, where exact iLQR with recycling missed 1.1 % of them in two runs of five
# (BENCHMARKS.md, "iLQR-TF with MuJoCo derivatives"). `-p solver:=ilqr` runs exact iLQR.
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr_tf
    recycle_every: 1
    tf_refresh_every: 0
    tf_confirm: true
