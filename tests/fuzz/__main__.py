"""``python -m tests.fuzz [--all] [--seed N] [--verbose]``: run the fuzzer, print the figures.

Without ``--all`` the fast subset of the normal suite; with it, the full set. Exit 1 if any
mutant broke the contract (each is listed, with what it did and what fondue said).
"""

from __future__ import annotations

import argparse
import sys

import fondue_cli  # noqa: F401  one BLAS thread, before numpy


def main(argv: list[str] | None = None) -> int:
    from tests.fuzz import FAST, FULL, SEED, run

    ap = argparse.ArgumentParser(prog="python -m tests.fuzz")
    ap.add_argument("--all", action="store_true", help="the full set instead of the fast subset")
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--verbose", action="store_true", help="one line per mutant")
    args = ap.parse_args(argv)

    def show(o) -> None:
        if args.verbose or o.verdict in ("crash", "hang", "unclean") or o.slow:
            print(f"{o.verdict:8} {o.seconds:6.2f} s  exit {o.code}  {o.slowest + ': ' if o.slowest else ''}"
                  f"{o.label[:160]}"
                  + (f"\n         {o.problem}" if o.problem else ""), flush=True)

    tally = run(FULL if args.all else FAST, args.seed, on=show)
    print(tally.table())
    return 1 if tally.bad() else 0


if __name__ == "__main__":
    sys.exit(main())
