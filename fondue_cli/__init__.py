"""fondue: tell robot arms *what* to achieve, not how to move.

The data path, one package per stage::

    task file -> task/ (typed, validated Task) -> planning/ (constraint rows, QP, Plan)
              -> run/ -> tracking/ -> backends/ -> logs/

Imports point down the layers (README.md, "How it works"; ``tests/test_layers.py``)::

    cli -> commands -> recipe -> run -> tracking -> backends -> logs -> output
        -> planning -> lqt -> task -> robot -> geometry -> sensors -> base
"""

__version__ = "0.1.0"
