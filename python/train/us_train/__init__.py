"""us_train: learn robotic ultrasound scanning from demonstrations (Deng et al. 2021)."""

__version__ = "0.1.0"
