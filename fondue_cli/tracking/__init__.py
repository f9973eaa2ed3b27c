"""Trackers: make the arms follow the plan (thesis 3.2), one control cycle at a time.

* :class:`RobotState` (what a backend measures), :class:`Command` (what it gets) and
  :class:`Discretization` are the backend protocol's (:mod:`fondue_cli.backends.base`);
* :mod:`.reference`: the plan per sample, in the backend's discretisation;
* :mod:`.lqr`, :mod:`.orientation`: per-axis DP LQT gains, the orientation LQT/MPC on S³;
* :mod:`.priority`, :mod:`.posture`: position/orientation priority, the nullspace posture
  (bounded, away from the joint limits, projected orthogonally);
* :mod:`.ik`, :mod:`.osc`, :mod:`.mpc`: the three trackers; :mod:`.factory`: pick one;
* :mod:`.safety`: saturation, stop conditions and the hold after a stop;
* :mod:`.joint_path`: the joints reaching the plan's start and the minimum-jerk joint path
  there, with its follower.
"""

from fondue_cli.backends.base import TORQUE, VELOCITY, Command, Discretization, RobotState

from .factory import CONTROLLERS, make_tracker
from .reference import Reference

__all__ = ["CONTROLLERS", "Command", "Discretization", "Reference", "RobotState", "TORQUE",
           "VELOCITY", "make_tracker"]
