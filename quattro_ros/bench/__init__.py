"""Every benchmark suite, on the applications floor (``quattro bench SUITE``).

``suites`` holds the command line and the replay suites (``iteration``,
``correctness``, ``mpc``); each other suite is the module of its name with a
``run_suite(args)``: ``tf``, ``tracking``, ``graph``, ``faults``, ``soak``, ``fpga``,
``peers``, ``robots``, ``dds_latency``. ``mujoco_tf`` (exact iLQR against iLQR-TF with one derivative
provider) runs as ``python -m quattro_ros.bench.mujoco_tf``. The measurements
they share: ``fpga_kernel`` (the kernel without a board), ``echo_node`` (the other
end of ``dds_latency``'s round trip), and ``benchmarks_md`` (the sections of
BENCHMARKS.md and the machine they ran on); those they share with ``quattro sweep``
are in ``quattro_ros.evaluation``.
"""
