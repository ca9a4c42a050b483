"""Assembly: controllers, predictors, references and policies built from plain settings.

Above control, inference and sim_bridge, below the nodes and the applications:
the MPC node, the blender, ``quattro sim``, the benches and data collection all
build what they run here (``factory``), so every entry point means the same
thing by each option. It is also the one place that picks the MuJoCo
derivative provider (``make_model(system, "mujoco")``).
"""
from quattro_ros.assembly.factory import (CONTROLLERS, DERIVATIVES, REFERENCES, default_model_path, make_model, make_mpc, make_policy,
                      make_predictor, make_reference)

__all__ = ["CONTROLLERS", "DERIVATIVES", "REFERENCES", "default_model_path", "make_model", "make_mpc",
           "make_policy", "make_predictor", "make_reference"]
