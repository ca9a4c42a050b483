"""Quattro ROS: transformer-accelerated iLQR (iLQR-TF) for ROS 2.

Layers, bottom up (each imports only those below it):
``systems`` -> ``control`` -> ``inference`` / ``learning`` -> ``middleware`` -> ``nodes``.
The control core (``systems``, ``control``) imports no ROS, DDS, MuJoCo or torch.
"""

__version__ = "0.1.0"
