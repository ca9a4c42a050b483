# Cart-pole with MuJoCo finite-difference derivatives: read after config/cartpole.yaml when
# `quattro launch cartpole -p derivatives:=mujoco`. Exact iLQR that begins every solve with the
# last solve's derivatives, shifted (recycle_every: 1), is about 4x faster per iteration than
# plain exact iLQR at the same closed-loop cost. iLQR-TF with the same recycling only ties it
# offline (its inference costs about what the 30-step linearization it saves does) and is
# no faster in the realtime graph (BENCHMARKS.md, "iLQR-TF with MuJoCo derivatives").
# `-p solver:=ilqr_tf` runs iLQR-TF.
/**/mpc_node:
  ros__parameters:
    derivatives: mujoco
    solver: ilqr
    recycle_every: 1
    tf_refresh_every: 0
    tf_confirm: true
