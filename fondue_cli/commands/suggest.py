"""A click group that answers a mistyped command with the closest one ("did you mean").

``fondue plam`` ends with ``No such command 'plam'. Did you mean 'plan'?`` and exit 2, like
any usage error. The closest names are those of :func:`difflib.get_close_matches` (a
similarity ratio 2M/T ≥ 0.6, M the characters of matching blocks, T both names' lengths),
best first.
"""

from __future__ import annotations

import click


def close_matches(name: str, names: list[str], n: int = 2) -> list[str]:
    """The commands among ``names`` closest to the mistyped ``name``, best first (at most ``n``)."""
    import difflib  # lazy: ~10 ms, only for a mistyped command

    return difflib.get_close_matches(name, names, n=n, cutoff=0.6)


class SuggestingGroup(click.Group):
    """A click group whose "No such command" names the closest commands."""

    def resolve_command(self, ctx: click.Context, args: list[str]):
        name = click.utils.make_str(args[0])
        if self.get_command(ctx, name) is None and not name.startswith("-"):
            matches = close_matches(name, self.list_commands(ctx))
            if matches:
                ctx.fail(f"No such command '{name}'. Did you mean "
                         + " or ".join(f"'{m}'" for m in matches) + "?")
        return super().resolve_command(ctx, args)
