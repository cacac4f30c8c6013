"""Where the items of a ``(define ...)`` list are in a text, and how an edit moves them.

The document reader (planner.lsp.document) reads a define list one item at a time; this module
finds the items (the parentheses outside comments, and the symbols between items)
and, after an edit, re-scans only the stretch between the unchanged prefix and suffix of the
text, shifting the items after it.
"""

from __future__ import annotations

import bisect
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from planner.lsp.document import Entry

PAREN = re.compile(r";[^\n]*|[()]")
SYMBOL = re.compile(r"[^\s();]+")


@dataclass(slots=True)
class Chunk:
    """An item of the define list in the current text: offsets, first line and column, entry."""

    start: int
    end: int
    line: int
    col: int
    text: str
    entry: Entry | None = None


def line_col(text: str, offset: int) -> tuple[int, int]:
    """1-based line and column of an offset."""
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


# ---------------------------------------------------------------- scanning
def scan_items(text: str, start: int, end: int, depth: int) -> tuple[list[tuple[int, int]], int] | None:
    """Items at depth 1 between ``start`` and ``end`` (entered at ``depth``) and the depth left.

    None when the range closes more lists than it opens.
    """
    items: list[tuple[int, int]] = []
    gap = start
    item_start = -1
    for m in PAREN.finditer(text, start, end):
        if depth == 1:
            items += [(s.start(), s.end()) for s in SYMBOL.finditer(text, gap, m.start())]
        ch = text[m.start()]
        if ch == "(":
            if depth == 1:
                item_start = m.start()
            depth += 1
        elif ch == ")":
            depth -= 1
            if depth == 1:
                items.append((item_start, m.end()))
            if depth < 1:
                return None
        gap = m.end()
    if depth == 1:
        items += [(s.start(), s.end()) for s in SYMBOL.finditer(text, gap, end)]
    return items, depth


def define_frame(text: str) -> tuple[int, int] | None:
    """Offsets of the single top-level list's '(' and ')', or None when the text is not one list."""
    opening = -1
    for m in PAREN.finditer(text):
        if text[m.start()] == "(":
            opening = m.start()
            break
        if text[m.start()] == ")":
            return None
    if opening < 0 or _outside_comments(text, 0, opening):
        return None
    depth = 0
    for m in PAREN.finditer(text, opening):
        ch = text[m.start()]
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
            if depth == 0:
                close = m.start()
                rest = text[close + 1:]
                if _outside_comments(rest, 0, len(rest)):
                    return None
                return opening, close
    return None


def _outside_comments(text: str, start: int, end: int) -> bool:
    """Whether ``text[start:end]`` holds anything but whitespace and comments."""
    return bool(re.sub(r";[^\n]*", "", text[start:end]).strip())


def chunks_at(text: str, items: list[tuple[int, int]], first: tuple[int, int, int] | None = None) -> list[Chunk]:
    """Chunks for item offsets, their lines counted from ``first`` (offset, line, col) or the start."""
    out = []
    at, line, col = first if first is not None else (0, 1, 1)
    for s, e in items:
        nl = text.count("\n", at, s)
        if nl:
            line += nl
            col = s - text.rfind("\n", at, s)
        else:
            col += s - at
        out.append(Chunk(s, e, line, col, text[s:e]))
        at = s
    return out


_BLOCK = 4096


def _common_prefix(a: str, b: str) -> int:
    """Length of the common prefix (block by block, then by bisection inside the block)."""
    n = min(len(a), len(b))
    at = 0
    while at < n and a[at:at + _BLOCK] == b[at:at + _BLOCK]:
        at += _BLOCK
    lo, hi = at, min(n, at + _BLOCK)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if a[at:mid] == b[at:mid]:
            lo = mid
        else:
            hi = mid - 1
    return min(lo, n)


def _common_suffix(a: str, b: str, limit: int) -> int:
    """Length of the common suffix, at most ``limit``."""
    la, lb = len(a), len(b)
    at = 0
    while at < limit and a[la - min(limit, at + _BLOCK):la - at] == b[lb - min(limit, at + _BLOCK):lb - at]:
        at = min(limit, at + _BLOCK)
    lo, hi = at, min(limit, at + _BLOCK)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if a[la - mid:la - at] == b[lb - mid:lb - at]:
            lo = mid
        else:
            hi = mid - 1
    return lo


def splice(old: str, open_at: int, close_at: int, chunks: list[Chunk], text: str) -> tuple[int, int, list[Chunk]] | None:
    """The new (open_at, close_at, chunk list) when an edit from ``old`` (its define list at
    ``open_at``..``close_at``, its ``chunks``) to ``text`` changed only items inside the define
    list; None otherwise."""
    p = _common_prefix(old, text)
    s = _common_suffix(old, text, min(len(old), len(text)) - p)
    old_end, delta = len(old) - s, len(text) - len(old)
    if p <= open_at or old_end > close_at:
        return None
    i = bisect.bisect_left([c.end for c in chunks], p)  # first chunk ending at or after p
    j = bisect.bisect_right([c.start for c in chunks], old_end) - 1  # last chunk starting at or before old_end
    ws = chunks[i - 1].end if i > 0 else open_at + 1
    we = chunks[j + 1].start + delta if j + 1 < len(chunks) else close_at + delta
    if we < ws:
        return None
    scanned = scan_items(text, ws, we, 1)
    if scanned is None or scanned[1] != 1:
        return None
    items = scanned[0]
    if items and items[-1][1] == we and we < len(text) and SYMBOL.match(text, we):
        return None  # the last new symbol runs into the next item
    if _comment_crosses(text, ws, we):
        return None
    before = chunks[:i]
    if before:
        last = before[-1]
        assert last.entry is not None
        anchor = (last.start, last.line, last.col)
    else:
        anchor = (0, 1, 1)
    middle = chunks_at(text, items, anchor)
    after: list[Chunk] = []
    if j + 1 < len(chunks):
        first_after = chunks[j + 1]
        new_start = first_after.start + delta
        ref = middle[-1] if middle else (before[-1] if before else None)
        if ref is not None:
            (line, col), at = (ref.line, ref.col), ref.start
            nl = text.count("\n", at, new_start)
            line, col = (line + nl, new_start - text.rfind("\n", at, new_start)) if nl else (line, col + new_start - at)
        else:
            line, col = line_col(text, new_start)
        dl, dc = line - first_after.line, col - first_after.col
        for c in chunks[j + 1:]:
            same_line = c.line == first_after.line
            after.append(Chunk(c.start + delta, c.end + delta, c.line + dl, c.col + (dc if same_line else 0), c.text))
    return open_at, close_at + delta, before + middle + after


def _comment_crosses(text: str, ws: int, we: int) -> bool:
    """Whether a comment that starts before ``we`` runs past it (it would hide the next item)."""
    for m in PAREN.finditer(text, ws, we):
        if text[m.start()] == ";" and m.end() == we and we < len(text) and text[we] != "\n":
            return True
    return False
