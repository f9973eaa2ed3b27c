"""fondue: tell robot arms *what* to achieve, not how to move.

The data path, one package per stage::

    task file -> task/ (typed, validated Task) -> planning/ (constraint rows, QP, Plan)
              -> run/ -> tracking/ -> backends/ -> logs/

Imports point down the layers (README.md, "How it works"; ``tests/test_layers.py``)::

    cli -> commands -> recipe -> run -> tracking -> backends -> logs -> output
        -> planning -> lqt -> task -> robot -> geometry -> sensors -> base

One BLAS thread: importing ``fondue_cli`` sets ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``
and ``MKL_NUM_THREADS`` to 1 (unless they are set already). fondue's matrices are small
(7x7 dynamics, 6x7 Jacobians, KKT solves of a few hundred rows) and a threaded BLAS makes them
8-100x slower. BLAS reads these variables once, when numpy loads it, so they act only when
``fondue_cli`` is imported before numpy: the ``fondue`` command and ``python -m fondue_cli``
always are, child processes started with ``-m fondue_cli...`` too, and scripts and tests
import ``fondue_cli`` first (benchmarks/*.py, tests/conftest.py). This is the only place
fondue sets them.
"""

import os as _os

__version__ = "0.1.0"

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_variable, "1")
