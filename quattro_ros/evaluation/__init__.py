"""Measurements of a gain predictor that the benchmarks (``quattro_ros.bench``) and ``quattro sweep``
(``quattro_ros.tools``) both take, on a floor below the two.

- ``latency``: a predictor's batch-1 call time;
- ``recorded_run``: the states of a closed-loop exact-iLQR run, to replay or to measure at;
- ``control_mse``: the paper's control MSE, one iLQR-TF iteration against one exact iteration.
"""
