"""Canonical PDDL layout: a deterministic pretty printer over the s-expression tree.

It changes only whitespace and letter case (PDDL is case-insensitive) and keeps every comment,
so parse -> format -> parse gives the same model. Layout: a list goes on one line when it fits
in WIDTH columns and holds no comment; ``define``, ``:action`` and the declaration sections
always break, one entry (or one ``names - type`` group) per line; indentation is 2 spaces.
"""

from __future__ import annotations

from domains.errors import PDDLSyntaxError
from planner.sexpr import Comment, Node, SList, Source, Sym, parse_text

WIDTH = 100
_ALWAYS_BREAK = {"define", ":action", ":init", ":predicates", ":objects", ":constants", ":types", ":functions"}
_KEEP_FIRST_LIST = {"forall", "exists", "when", ":derived"}
_KEYED = {":action"}


def _text(n: Node) -> str:
    return n.text if isinstance(n, Sym) else ""


def _start(n: Node) -> tuple[int, int]:
    return (n.line, n.col)


def _end(n: Node) -> tuple[int, int]:
    return (n.line, n.col + len(n.text)) if isinstance(n, Sym) else (n.end_line, n.end_col)


class _Printer:
    def __init__(self, comments: tuple[Comment, ...]) -> None:
        self.comments = list(comments)
        self.used: set[int] = set()

    def take(self, lo: tuple[int, int], hi: tuple[int, int]) -> list[str]:
        """Comments strictly between two source positions, not yet printed."""
        out = []
        for i, c in enumerate(self.comments):
            if i not in self.used and lo < (c.line, c.col) < hi:
                self.used.add(i)
                out.append(c.text)
        return out

    def has_comment(self, n: Node) -> bool:
        if isinstance(n, Sym) or n.line == 0:
            return False
        lo, hi = _start(n), _end(n)
        return any(lo < (c.line, c.col) < hi for c in self.comments)

    def flat(self, n: Node) -> str:
        if isinstance(n, Sym):
            return n.text
        return "(" + " ".join(self.flat(c) for c in n.items) + ")"

    def lines(self, n: Node, indent: int) -> list[str]:
        """The node as lines; the first line has no indentation (the caller places it)."""
        if isinstance(n, Sym):
            return [n.text]
        head = n.items[0].text if n.items and isinstance(n.items[0], Sym) else ""
        if head not in _ALWAYS_BREAK and not self.has_comment(n):
            text = self.flat(n)
            if indent + len(text) <= WIDTH:
                return [text]
        if head in _ALWAYS_BREAK and not self.has_comment(n) and len(n.items) <= 1:
            return [self.flat(n)]
        return self.broken(n, head, indent)

    def broken(self, n: SList, head: str, indent: int) -> list[str]:
        if head == ":requirements" and not self.has_comment(n):
            return self.filled(n, indent)
        items = list(n.items)
        first: list[Node] = []
        # Keep on the opening line: the head, following names, and a quantifier's variable list.
        while items and isinstance(items[0], Sym) and (not first or not items[0].text.startswith(":")):
            if first and head in (":objects", ":constants", ":types", ":requirements"):
                break
            first.append(items.pop(0))
        if head in _KEEP_FIRST_LIST and items and isinstance(items[0], SList) and head != "when":
            first.append(items.pop(0))
        if head == "define" and items and isinstance(items[0], SList):
            first.append(items.pop(0))
        opening = "(" + " ".join(self.flat(x) for x in first)
        inner = indent + 2
        pad = " " * inner
        out = [opening]
        prev_end = _end(first[-1]) if first else (n.line, n.col)
        for group in self.groups(items, head):
            start = _start(group[1][0])
            for c in self.take(prev_end, start) if n.line else []:
                out.append(pad + c)
            out.extend(self.group_lines(group, inner))
            prev_end = _end(group[1][-1])
        tail = self.take(prev_end, (n.end_line, n.end_col)) if n.line else []
        for c in tail:
            out.append(pad + c)
        if tail or len(out) == 1:
            out.append(" " * indent + ")") if tail else out.__setitem__(0, out[0] + ")")
        else:
            out[-1] += ")"
        return out

    def filled(self, n: SList, indent: int) -> list[str]:
        """Words packed into lines of at most WIDTH columns (for ':requirements')."""
        words = [self.flat(x) for x in n.items]
        lines = ["(" + words[0]]
        pad = " " * (indent + len(words[0]) + 2)
        for w in words[1:]:
            used = len(lines[-1]) + (indent if len(lines) == 1 else 0)
            if used + 1 + len(w) + 1 <= WIDTH or lines[-1] == "(" + words[0]:
                lines[-1] += " " + w
            else:
                lines.append(pad + w)
        lines[-1] += ")"
        return lines

    def groups(self, items: list[Node], head: str) -> list[tuple[str, list[Node]]]:
        """Entries printed together: ('pair', [':key', value]), ('typed', names - type), ('one', [x])."""
        out: list[tuple[str, list[Node]]] = []
        i = 0
        typed = head in (":objects", ":constants", ":types", ":parameters") or all(
            isinstance(x, Sym) for x in items
        )
        while i < len(items):
            x = items[i]
            if isinstance(x, Sym) and x.text.startswith(":") and i + 1 < len(items) and head in _KEYED:
                out.append(("pair", [x, items[i + 1]]))
                i += 2
                continue
            if head == ":functions" and isinstance(x, SList) and i + 2 < len(items) and _text(items[i + 1]) == "-":
                out.append(("typed", items[i : i + 3]))  # '(f ?x - t) - number' on one line
                i += 3
                continue
            if typed and isinstance(x, Sym) and x.text != "-":
                j = i
                while j < len(items) and isinstance(items[j], Sym) and _text(items[j]) != "-":
                    j += 1
                if j + 1 < len(items) and _text(items[j]) == "-":
                    out.append(("typed", items[i : j + 2]))
                    i = j + 2
                    continue
            out.append(("one", [x]))
            i += 1
        return out

    def group_lines(self, group: tuple[str, list[Node]], indent: int) -> list[str]:
        kind, nodes = group
        pad = " " * indent
        if kind == "typed":
            return [pad + " ".join(self.flat(g) for g in nodes)]
        if kind == "pair":
            key, value = nodes
            assert isinstance(key, Sym)
            sub = self.lines(value, indent + len(key.text) + 1)
            return [pad + key.text + " " + sub[0], *sub[1:]]
        sub = self.lines(nodes[0], indent)
        return [pad + sub[0], *sub[1:]]

    def document(self, nodes: tuple[Node, ...]) -> str:
        out: list[str] = []
        prev = (0, 0)
        for n in nodes:
            out.extend(self.take(prev, _start(n)))
            out.extend(self.lines(n, 0))
            prev = _end(n)
        out.extend(self.take(prev, (10**9, 0)))
        return "\n".join(out) + "\n"


def format_source(source: Source) -> str:
    """Canonical text of a parsed source (comments kept)."""
    return _Printer(source.comments).document(source.nodes)


def format_text(text: str, *, file: str = "<string>") -> str:
    """Canonical text of PDDL text; raises PDDLSyntaxError when it does not parse."""
    return format_source(parse_text(text, file=file))


def format_tree(nodes: tuple[Node, ...]) -> str:
    """Canonical text of a generated tree (nodes with line 0, no comments)."""
    return _Printer(()).document(nodes)


__all__ = ["PDDLSyntaxError", "WIDTH", "format_source", "format_text", "format_tree"]
