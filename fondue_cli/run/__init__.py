"""The run, on any backend: plan → move to the start → track → stop.

:mod:`.loop` the :class:`~.loop.Run` and its phases, :mod:`.outcome` how a run ended (a
:class:`~fondue_cli.backends.base.Stop` and its reason) and what it did, :mod:`.report` its
figures, :mod:`.start` the plan from the arms' current poses, :mod:`.session` `fondue run
TASK` for every backend (load, log, run, finish), :mod:`.robots` a run on real Pandas,
:mod:`.synthetic` a run without a simulator (for the log's tests and benchmark).
"""
