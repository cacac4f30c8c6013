"""Which scans show which object or state: time windows, topics, and annotation topics.

``parse_selection`` / ``parse_object`` read the ``--state`` / ``--object`` texts; ``annotated``
turns an annotation topic ("object bolt", "state", "none") into the same selections.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from domains.errors import BagError
from perception.bags.decoders import stamp_ns
from perception.bags.reader import Bag


@dataclass(frozen=True)
class Selection:
    """Which scans: a topic (None = the scan topic) and a time window (s from the bag's start)."""

    topic: str | None = None
    start_s: float = -math.inf
    end_s: float = math.inf

    def holds(self, topic: str, t_s: float) -> bool:
        return (self.topic is None or self.topic == topic) and self.start_s <= t_s < self.end_s

    def describe(self) -> str:
        win = "" if (self.start_s, self.end_s) == (-math.inf, math.inf) else f"{_num(self.start_s)}:{_num(self.end_s)}"
        return "@".join(p for p in (self.topic or "", win) if p) or "all"


def _num(x: float) -> str:
    return "" if math.isinf(x) else f"{x:g}"


_WINDOW = re.compile(r"^\s*([-+0-9.eE]*)\s*:\s*([-+0-9.eE]*)\s*$")


def parse_selection(text: str) -> Selection:
    """``START:END`` (s from the bag start; either may be empty), ``/topic`` or ``/topic@START:END``."""
    s = text.strip()
    topic: str | None = None
    if s.startswith("/"):
        topic, _, s = s.partition("@")
        if not s:
            return Selection(topic)
    m = _WINDOW.match(s)
    if not m:
        raise BagError(f"'{text}': expected START:END in seconds from the bag's start, /topic or /topic@START:END")
    try:
        a = float(m.group(1)) if m.group(1) else -math.inf
        b = float(m.group(2)) if m.group(2) else math.inf
    except ValueError:
        raise BagError(f"'{text}': START and END must be numbers of seconds") from None
    if not a < b:
        raise BagError(f"'{text}': the window must end after it starts")
    return Selection(topic, a, b)


def parse_object(text: str) -> tuple[str, Selection]:
    """``ID=SELECTION`` (``bolt=12:30``, ``bolt=/scans/bolt``)."""
    oid, sep, rest = text.partition("=")
    if not sep or not oid.strip() or not rest.strip():
        raise BagError(f"'{text}': expected ID=START:END or ID=/topic (e.g. bolt=12.5:40)")
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", oid.strip()):
        raise BagError(f"'{oid}': an object id is letters, digits, '-', '_' or '.'")
    return oid.strip(), parse_selection(rest)


def annotated(bag: Bag, topic: str, clock: str) -> tuple[list[tuple[str, Selection]], list[Selection]]:
    """Windows from an annotation topic: 'object ID' and 'state [i]' open one, 'none' closes it."""
    marks = []
    for k, t, msg in bag.messages(topic):
        marks.append(((stamp_ns(msg, t, clock) - bag.start_ns) / 1e9, str(getattr(msg, "data", "")).split(), k))
    marks.sort(key=lambda m: m[0])
    objects: list[tuple[str, Selection]] = []
    states: dict[int, Selection] = {}
    for i, (t0, words, k) in enumerate(marks):
        t1 = marks[i + 1][0] if i + 1 < len(marks) else math.inf
        word = words[0].lower() if words else "none"
        if word in ("none", "end", "stop", "skeleton", "demonstration"):
            continue
        if word == "object" and len(words) == 2:
            oid, _ = parse_object(f"{words[1]}=0:1")  # checks the id
            objects.append((oid, Selection(None, t0, t1)))
        elif word == "state" and (len(words) == 1 or (len(words) == 2 and words[1].isdigit())):
            n = int(words[1]) if len(words) == 2 else max(states, default=0) + 1
            states[n] = Selection(None, t0, t1)
        else:
            raise BagError(f"{topic} message {k}: '{' '.join(words)}' is not an annotation; "
                           "use 'object ID', 'state [i]' or 'none'")
    if states and sorted(states) != list(range(1, len(states) + 1)):
        raise BagError(f"{topic}: states are numbered {sorted(states)}; expected 1..{len(states)}")
    return objects, [states[i] for i in sorted(states)]
