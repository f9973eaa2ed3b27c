"""Backends: where the commands go. :mod:`.base` the protocol and the words it shares with
the run and the trackers (also for the Franka backend), :mod:`.sim` the PyBullet world,
:mod:`.franka` real Pandas through pylibfranka (with :mod:`.franka_link` the binding, the
addresses and sockets, :mod:`.franka_limits` the Panda's limits on a command,
:mod:`.franka_timing` the cycles' timing and its statistics, :mod:`.franka_fault` what a
failed call means), :mod:`.fci` the robots' FCI emulated."""

from fondue_cli.quiet import quiet_c_output as _quiet

with _quiet():  # PyBullet prints its build time on stdout when first imported
    import pybullet as _pybullet  # noqa: F401
