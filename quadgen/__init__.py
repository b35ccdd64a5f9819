"""quadgen: a generated, verified sequential CBF-CLF-QP controller for a 3D quadrotor."""
__version__ = "0.1.0"

from .types import Command, Obstacle, Reference, State  # noqa: E402,F401
