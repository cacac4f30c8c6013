"""The shared vocabulary (docs/formats.md, "Vocabulary"): actions, their tools, states and abilities, object ids."""

from __future__ import annotations

import re

#: The nine demonstrated actions, in the paper's order (Table 2 rows: tool actions first).
ACTIONS: tuple[str, ...] = (
    "hammering",
    "screwing",
    "wrenching",
    "sawing",
    "drilling",
    "rasping",
    "fixing",
    "inserting",
    "aligning",
)

#: The tool each action needs (None: the bare gripper).
TOOL_FOR_ACTION: dict[str, str | None] = {
    "hammering": "hammer",
    "screwing": "screwdriver",
    "wrenching": "wrench",
    "sawing": "saw",
    "drilling": "drill",
    "rasping": "wood-planer",
    "fixing": "g-clamp",
    "inserting": None,
    "aligning": None,
}

#: The part state (PDDL constant of type `state`) an action produces (Fig. 10).
STATE_FOR_ACTION: dict[str, str] = {
    "inserting": "inserted",
    "hammering": "hammered-in",
    "wrenching": "wrenched-to-angle",
    "aligning": "aligned",
    "screwing": "screwed-in",
    "sawing": "sawn",
    "drilling": "drilled",
    "rasping": "rasped",
    "fixing": "fixed",
}

#: The ability (PDDL constant of type `ability`) a gripper needs for an action; distinct from
#: action names and from object ids (Fig. 10's `screw` is both a part and an ability).
ABILITY_FOR_ACTION: dict[str, str] = {
    "inserting": "can-insert",
    "hammering": "can-hammer",
    "wrenching": "can-wrench",
    "aligning": "can-align",
    "screwing": "can-screw",
    "sawing": "can-saw",
    "drilling": "can-drill",
    "rasping": "can-rasp",
    "fixing": "can-fix",
}

#: The paper's parts (Fig. 11); `baseboard` is the red board.
#: Actions that drive a threaded part along its thread: its turn follows from its slide.
THREAD_ACTIONS: tuple[str, ...] = ("screwing",)

PART_IDS: tuple[str, ...] = ("baseboard", "bolt", "nut", "screw")
#: The paper's tools (Fig. 11).
TOOL_IDS: tuple[str, ...] = ("hammer", "screwdriver", "wrench", "saw", "g-clamp", "drill", "wood-planer")
#: Every catalogue id of the paper's scenario.
OBJECT_IDS: tuple[str, ...] = PART_IDS + TOOL_IDS
#: PDDL gripper objects (MuJoCo sites are the same names with `_`).
GRIPPERS: tuple[str, ...] = ("left-gripper", "right-gripper")

#: Assembled parts: cp1, cp2, ... in the order the steps create them.
COMPOSITE_RE = re.compile(r"^cp([1-9][0-9]*)$")
#: A PDDL-safe object name (what ids in skill scripts and catalogues must look like).
NAME_RE = re.compile(r"^[a-z][a-z0-9_-]*$")


def is_composite(name: str) -> bool:
    """True for an assembled-part name `cp<N>` (N >= 1)."""
    return COMPOSITE_RE.match(name) is not None


def composite_index(name: str) -> int:
    """N of `cp<N>`; raises ValueError for other names."""
    m = COMPOSITE_RE.match(name)
    if m is None:
        raise ValueError(f"{name!r} is not an assembled-part name cp<N>")
    return int(m.group(1))
