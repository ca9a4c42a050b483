"""The gain transformer and its checkpoints (torch, safetensors, model cards).

Below inference, which loads these checkpoints behind the predictor protocol;
training (``quattro_ros.learning``) and data collection are applications on top.
"""
