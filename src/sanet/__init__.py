"""sanet: SA-Net state-action recognition from RGB-D streams for learning from observation."""

__version__ = "0.1.0"
