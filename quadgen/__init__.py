"""quadgen: a generated, verified sequential CBF-CLF-QP controller for a 3D quadrotor."""
__version__ = "0.1.0"

from .types import Command, Obstacle, Reference, State  # noqa: E402,F401
from .params import Params, ParamsError, sigma_report  # noqa: E402,F401
from .controller import SequentialController  # noqa: E402,F401
from .sensing import RangeSensor  # noqa: E402,F401
