# Quadrotor graph parameters (ROS 2 params-file format); see config/cartpole.yaml.
/**/sim_node:
  ros__parameters:
    system: quadrotor
    # p [m], v [m/s] world, roll, pitch, yaw [rad], body rates [rad/s]
    initial_state: [0.2, -0.2, 0.3, 0.0, 0.0, 0.0, 0.1, -0.1, 0.3, 0.0, 0.0, 0.0]
    sim_mode: realtime
    lockstep_timeout: 1.0
    duration: 0.0
    control_every: 20                       # 20 MuJoCo steps of 1 ms per control period (50 Hz)
    wait_for_nodes: [mpc_node, blender_node]
/**/mpc_node:
  ros__parameters:
    system: quadrotor
    horizon: 50
    dt: 0.01
    solver: ilqr                            # realtime default: with analytic derivatives exact iLQR is faster than one inference (BENCHMARKS.md); -p solver:=ilqr_tf to use the model
    prompt_len: 1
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
    model_path: ""                          # "" = models/quadrotor
    max_iterations: 10
    tolerance: 1.0e-4
    rate_hz: 0.0
    stale_timeout: 0.2                      # wall s a state may wait to be solved
    derivatives: analytic
    reference: hover                        # or figure8
/**/blender_node:
  ros__parameters:
    system: quadrotor
    eps_low: 0.05
    eps_high: 1.0
    stale_timeout: 0.0                      # s of state time; 0 = 2 control periods, also the most
    mpc_wait: 0.0
    reference: hover
