"""Backends: where the commands go. :mod:`.base` the protocol and the words it shares with
the run and the trackers (also for the Franka backend), :mod:`.sim` the PyBullet world,
:mod:`.franka` real Pandas through pylibfranka, :mod:`.fci` the robots' FCI emulated."""

from fondue_cli.quiet import quiet_c_output as _quiet

with _quiet():  # PyBullet prints its build time on stdout when first imported
    import pybullet as _pybullet  # noqa: F401
