"""The control core: iLQR / iLQR-TF, LQR, the blend law and the MPC controller.

Imports no ROS, DDS, MuJoCo or torch: predictors come in through the
``GainPredictor`` protocol (``control.predictor``).
"""
from .ilqr import ILQRResult, Problem, backward, forward_pass, partial_backward_pass, solve
from .lqr import LQRController, blend, blend_weight, lqr_gain
from .mpc import MPCController, SolveReport
from .predictor import GainPredictor, PredictorError, gains_to_tokens, tokens_to_gains
from .reference import ConstantReference, FigureEight
from .settings import SOLVERS, SolverSettings

__all__ = ["ILQRResult", "Problem", "backward", "forward_pass", "partial_backward_pass", "solve",
           "LQRController", "blend", "blend_weight", "lqr_gain", "MPCController", "SolveReport",
           "GainPredictor", "PredictorError", "gains_to_tokens", "tokens_to_gains", "ConstantReference",
           "FigureEight", "SOLVERS", "SolverSettings"]
