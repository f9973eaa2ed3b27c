"""The Franka Control Interface (FCI): its wire format and an emulator of it.

:mod:`.protocol` the structs and numbers of libfranka 0.21's protocol (v10); :mod:`.robot_model`
the URDF and end-effector load the robot reports, derived from fondue's Panda model;
:mod:`.bridge` the emulated robots' bodies (fondue's PyBullet simulation with the firmware's
gravity compensation, brakes and reflexes); :mod:`.server` the emulator's TCP/UDP server and
clock (``fondue fci-sim``); :mod:`.client` a handshake with timeouts, before libfranka connects;
:mod:`.watchdog` the deadlines that keep a silent robot from hanging the pylibfranka client.

Nothing here imports pylibfranka: the emulator runs without it, the client side is
:mod:`fondue_cli.backends.franka`.
"""
