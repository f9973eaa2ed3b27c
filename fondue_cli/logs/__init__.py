"""The MCAP log of runs and plans (``docs/log-format.md``).

:mod:`.record` (a run's record: its rows, events and the Sink protocol), :mod:`.writer`
(RunLogWriter: chunks of samples in, one zstd MCAP out), :mod:`.background` (the same in a
writer process), :mod:`.run_sink` (the run's Sink), :mod:`.info` and
:mod:`.recover` (``fondue log inspect``: :mod:`.facts` from the summary or a scan), :mod:`.repair`,
:mod:`.view` (Rerun), :mod:`.plot` (PNG), :mod:`.channels` (topics, frames, units), :mod:`.cdr`
(vectorised ROS 2 messages).
"""
