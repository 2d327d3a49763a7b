"""Pure-Python control laws (no ROS): each has ``reset(...)`` and ``update(t, ...) -> output``.

* :mod:`.intent` — high level FARC/FDRC, eqs. (7)–(12)
* :mod:`.differentiator` — output differential observer, eq. (13)
* :mod:`.pid` — C1, eq. (47)
* :mod:`.arc` — C2/C3 with the adaptive robust observer, eqs. (14)–(35)
* :mod:`.cascade` — the wiring of the above that the batch runner and the ROS nodes share
"""
from .arc import ArcController, nominal_theta_q
from .differentiator import DesiredTrajectory, OutputDifferentiator
from .gains import ControllerGains
from .intent import IntentOutput, MotionIntentController
from .pid import PidController
from .types import LowLevelOutput

__all__ = ["ArcController", "nominal_theta_q", "DesiredTrajectory", "OutputDifferentiator", "ControllerGains",
           "IntentOutput", "MotionIntentController", "PidController", "LowLevelOutput"]
