"""flockenv: 3D self-propelled-particle flocks with speed control, for physics and RL."""

__version__ = "0.1.0"
