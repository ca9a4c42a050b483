# Cart-pole with MuJoCo finite-difference derivatives: read after config/cartpole.yaml when
# `quattro launch cartpole -p derivatives:=mujoco`. Here exact iLQR that begins every solve
# with the last solve's derivatives, shifted (recycle_every: 1), is the fastest solver: about
# 6x faster than plain exact iLQR at the same closed-loop cost, and 1.3x faster than iLQR-TF
# with the same recycling, whose inference costs more than the 30-step linearization it saves
# (BENCHMARKS.md, "iLQR-TF with MuJoCo derivatives"). `-p solver:=ilqr_tf` runs iLQR-TF.
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr
    recycle_every: 1
    tf_refresh_every: 0
