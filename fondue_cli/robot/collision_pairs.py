"""Which pairs of bodies the collision model checks, and why it leaves the others out.

:func:`checked_pairs` lists every pair of bodies that is checked, and every other pair with
the reason (in this order of precedence): an object held in that hand (the hand and fingers
that hold it), an object being grasped (:class:`~fondue_cli.robot.collision.CollisionModel`
``grasps``: the fingers of that arm and the object), pairs a recipe step allows
(``allowed``, e.g. ``allow_contact: [spatula, caquelon]``), adjacent links, bodies fixed
together (on the same joint, or both fixed in the world: they cannot move relative to each
other), link1 of an arm standing upright on the table (it turns about the vertical: its
distance to the table never changes; :func:`standing_on_table`) and link pairs that never
come within 1 cm (:mod:`.self_collision`, by sampling). Every other pair — each link against
every link of the other arms, every object, the table and every held object, non-adjacent
links of one arm, held objects against everything but their hand — is checked.

:func:`resolve` reads the names a caller gives a pair by: an object, ``table``, an arm (all
its links), ``arm:link`` (``left:hand`` the hand and both fingers, ``left:fingers`` the
fingers) or a body's full name.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from .collision_results import Exclusion, Pair
from .collision_scene import Table
from .collision_shapes import Body
from .model import PandaModel
from .self_collision import ADJACENT, NEVER_CLOSE

FINGERS: tuple[str, str] = ("panda_leftfinger", "panda_rightfinger")
HAND: tuple[str, ...] = ("panda_hand",) + FINGERS


def resolve(bodies: Sequence[Body], arms: Sequence[str], name: str, what: str) -> set[int]:
    """Body indices a user's name stands for (see the module docstring), with an error that
    lists the names there are."""
    names = [b.name for b in bodies]
    if name in names:
        return {names.index(name)}
    if name in ("table", "the table"):
        found = {i for i, b in enumerate(bodies) if b.kind == "table"}
    elif name in arms:
        found = {i for i, b in enumerate(bodies) if b.kind == "link" and b.arm == name}
    elif ":" in name:
        arm, _, link = name.partition(":")
        # ``hand``: the hand and both fingers (what closes on an object); ``fingers``: both
        links = set(FINGERS) if link == "fingers" else set(HAND) if link == "hand" else {link, f"panda_{link}"}
        found = {i for i, b in enumerate(bodies)
                 if b.kind == "link" and b.arm == arm and b.label in links}
    else:
        found = {i for i, b in enumerate(bodies) if b.kind in ("object", "held") and b.label == name}
    if not found:
        objects = sorted({b.label for b in bodies if b.kind in ("object", "held")})
        raise ValueError(
            f"{what}: '{name}' names no body of the collision model; use an object "
            f"({', '.join(objects) or 'none'}), 'table', an arm ({', '.join(arms)}) "
            "or arm:link (e.g. left:hand, left:fingers, left:panda_link5)")
    return found


def standing_on_table(table: Table | None, arms: Mapping[str, PandaModel]) -> set[str]:
    """Arms whose base stands upright on the table's top, inside its outline."""
    if table is None:
        return set()
    center, size = table.outline(np.array([m.base.translation for m in arms.values()]))
    out = set()
    for arm, model in arms.items():
        base = model.base
        p, z = base.translation, base.rotation[:, 2]
        inside = np.all(np.abs(p[:2] - center) <= 0.5 * size)
        if inside and abs(p[2] - table.height) <= 1e-3 and z[2] >= 1.0 - 1e-9:
            out.add(arm)
    return out


def checked_pairs(bodies: Sequence[Body], anchors: Mapping[int, set[int]], arms: Sequence[str],
                  grasps: Iterable[tuple[str, str]], allowed: Iterable[tuple[str, str]],
                  standing: set[str]) -> tuple[list[tuple[int, int]], list[Exclusion]]:
    """The checked pairs (i, j) of ``bodies`` (i < j) and the exclusions of all others
    (module docstring). ``anchors``: per body the anchors of its pieces (0 = the world);
    ``standing``: the arms standing on the table (:func:`standing_on_table`)."""
    B = bodies
    special: dict[frozenset[int], str] = {}
    for arm, obj in grasps:
        if arm not in arms:
            raise ValueError(f"grasp: unknown arm '{arm}' (arms: {', '.join(arms)})")
        for i in resolve(B, arms, f"{arm}:fingers", "grasp"):
            for j in resolve(B, arms, obj, f"grasp by arm '{arm}'"):
                special.setdefault(frozenset((i, j)), f"the fingers of arm '{arm}' grasp '{obj}'")
    for x, y in allowed:
        for i in resolve(B, arms, x, "allowed contact"):
            for j in resolve(B, arms, y, "allowed contact"):
                if i != j:
                    special.setdefault(frozenset((i, j)), f"allowed to touch ({x}, {y})")
    pairs, excluded = [], []
    for i, j in itertools.combinations(range(len(B)), 2):
        a, b = B[i], B[j]
        reason = None
        held, other = (a, b) if a.kind == "held" else (b, a)
        if held.kind == "held" and other.kind == "link" and other.arm == held.arm and other.label in HAND:
            reason = "held in this hand"
        elif frozenset((i, j)) in special:
            reason = special[frozenset((i, j))]
        elif a.kind == b.kind == "link" and a.arm == b.arm and frozenset((a.label, b.label)) in ADJACENT:
            reason = "adjacent links"
        elif len(anchors[i]) == 1 and anchors[i] == anchors[j]:
            reason = "both fixed in the world" if anchors[i] == {0} else "fixed together (same joint)"
        elif (b.kind == "table" and a.kind == "link" and a.label == "panda_link1"
              and a.arm in standing):
            reason = "link1 turns about the vertical axis of a base on the table (constant distance)"
        elif a.kind == b.kind == "link" and a.arm == b.arm and frozenset((a.label, b.label)) in NEVER_CLOSE:
            reason = (f"never within 1 cm (sampled minimum "
                      f"{NEVER_CLOSE[frozenset((a.label, b.label))] * 1e3:.1f} mm)")
        if reason is None:
            pairs.append((i, j))
        else:
            excluded.append(Exclusion(Pair(a.name, b.name), reason))
    return pairs, excluded
