"""fondue: tell robot arms *what* to achieve, not how to move.

The data path, one package per stage::

    task file -> task/ (typed, validated Task) -> planning/ (constraint rows, QP, Plan)
              -> tracking/ -> backends/ -> logs/
"""

__version__ = "0.1.0"
