# Cart-pole graph parameters (ROS 2 params-file format). Keys match the nodes in any
# namespace (`/**/<node>`), so `ros2 launch quattro_ros cartpole.launch.py` and
# `quattro launch cartpole` read the same file. `quattro launch -p name:=value` overrides.
/**/sim_node:
  ros__parameters:
    system: cartpole
    initial_state: [0.3, 0.0, 0.4, 0.0]     # x [m], xdot, theta [rad from upright], thetadot
    sim_mode: realtime                      # or lockstep
    lockstep_timeout: 1.0                   # wall s
    duration: 0.0                           # sim s, 0 = forever
    control_every: 1                        # 1 MuJoCo step of 10 ms per control period (100 Hz)
    wait_for_nodes: [mpc_node, blender_node]   # the controllers; other state readers do not start it
/**/mpc_node:
  ros__parameters:
    system: cartpole
    horizon: 30
    dt: 0.01
    solver: ilqr_tf
    prompt_len: 5
    inference_backend: torch
    fpga_transport: cosim
    fpga_number_type: float                  # or fixed: ap_fixed<fpga_fixed_width, fpga_fixed_int_bits>
    fpga_fixed_width: 12
    fpga_fixed_int_bits: 5
    fpga_par: 16                             # cosim build: input columns x outputs per cycle
    fpga_par_out: 1
    fpga_bitstream: ""                       # pynq: the .bit built from hls/
    fpga_xclbin: ""                          # xrt: the .xclbin
    fpga_kernel_config: ""                   # "" = the quattro_config.h beside the image
    model_path: ""                          # "" = models/cartpole
    max_iterations: 10
    tolerance: 1.0e-4
    rate_hz: 0.0                            # 0 = solve on each state
    stale_timeout: 0.2                      # wall s a state may wait to be solved
    derivatives: analytic
    reference: hover
/**/blender_node:
  ros__parameters:
    system: cartpole
    eps_low: 0.05
    eps_high: 1.0
    stale_timeout: 0.0                      # s of state time; 0 = 2 control periods, also the most
    mpc_wait: 0.0                           # quattro launch --mode lockstep sets 0.5
    reference: hover
