"""The ``fpga`` backend: the transformer's decoder layers on the HLS kernel in ``hls/``.

- ``backend``: ``FpgaBackend``, the gain predictor (registered as ``fpga``);
- ``params``: its settings as ROS parameters and CLI flags, and the default number type;
- ``transports``: how the kernel is reached (cosim, pynq, xrt, emulate);
- ``build``: compiling the kernel's C simulation (the cosim transport's library);
- ``emulation``: the ap_fixed C simulation's arithmetic in numpy/numba (the emulate transport);
- ``layout``: the kernel's shape, weight order and files;
- ``export``: a checkpoint -> the kernel's weights, config and test vectors (``quattro export-hls``);
- ``cycles``: the cycle and resource ESTIMATE read from the kernel's sources.

Nothing is imported here: ``params`` (read by ``mpc_node``'s parameter table) stays free of numpy
and torch, and each module loads only what it uses.
"""
