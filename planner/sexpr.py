"""PDDL text -> s-expression tree with source positions and comments.

The lexical level of PDDL is small: ``(``, ``)``, ``;`` comments and symbols. One regular
expression reads it; a stack builds the lists. ``?`` always starts a new symbol, as in VAL and
Fast Downward, so ``(aircraft?a)`` is the two symbols ``aircraft`` and ``?a`` (with a warning,
since it is usually a missing space).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from domains.errors import PDDLSyntaxError, PDDLWarning


@dataclass(frozen=True)
class Sym:
    """An atom of the text (a name, variable, keyword or number), lower-cased, with position."""

    text: str
    line: int
    col: int


@dataclass(frozen=True)
class SList:
    """A parenthesised list; ``line``/``col`` locate its '(' and ``end_line``/``end_col`` its ')'."""

    items: tuple[Node, ...]
    line: int
    col: int
    end_line: int
    end_col: int


Node = Sym | SList


@dataclass(frozen=True)
class Comment:
    """A ``;`` comment (text includes the ``;``)."""

    text: str
    line: int
    col: int


@dataclass(frozen=True)
class Source:
    """A parsed text: top-level nodes, every comment in order, and the lexical warnings."""

    file: str
    nodes: tuple[Node, ...]
    comments: tuple[Comment, ...] = field(default=())
    warnings: tuple[PDDLWarning, ...] = field(default=())


# one token per match: a comment, a parenthesis or a symbol ('?' starts a new one)
_TOKEN = re.compile(r"(;[^\n]*)|([()])|(\??[^\s();?]+|\?)")


def decode(data: bytes, *, file: str) -> str:
    """Bytes -> text; raises PDDLSyntaxError for binary or empty input."""
    if b"\x00" in data[:65536]:
        raise PDDLSyntaxError("binary file, not PDDL text", file=file, line=1, column=1)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        col = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise PDDLSyntaxError("binary file or not UTF-8 text", file=file, line=line, column=col) from None
    return text


def _check_balance(text: str, file: str) -> None:
    """Report the first unmatched ')' or the '(' most likely left unclosed.

    When a line starting with '(' is indented no deeper than the line that opened a
    still-open list, that list probably lacks its ')': the innermost such list is reported
    (clearer than the outermost '(define' a parser would blame). Run only on unbalanced text.
    """
    stack: list[tuple[int, int, int]] = []  # (line, col, indentation of the opening line)
    suspect: tuple[int, int] | None = None
    for number, raw in enumerate(text.split("\n"), start=1):
        code = raw
        indent = len(code) - len(code.lstrip(" \t"))
        if suspect is None and code.lstrip().startswith("("):
            for ln, cl, ind in reversed(stack):
                if ln < number and ind >= indent and (ln, cl) != (stack[0][0], stack[0][1]):
                    suspect = (ln, cl)
                    break
        for col, ch in enumerate(code, start=1):
            if ch == ";":
                break
            if ch == "(":
                stack.append((number, col, indent))
            elif ch == ")":
                if not stack:
                    raise PDDLSyntaxError("unmatched ')'", file=file, line=number, column=col)
                stack.pop()
    if stack:
        ln, cl = suspect if suspect is not None else stack[-1][:2]
        raise PDDLSyntaxError("unclosed '(': missing ')' before the end of the file", file=file, line=ln, column=cl)


def parse_text(text: str, *, file: str = "<string>") -> Source:
    """Parse PDDL text into s-expressions; raises PDDLSyntaxError (empty, unbalanced, bad chars)."""
    if "\x00" in text:
        raise PDDLSyntaxError("binary file, not PDDL text", file=file, line=1, column=1)
    comments: list[Comment] = []
    warnings: list[PDDLWarning] = []
    stack: list[tuple[list[Node], int, int]] = []  # (items, line, col) of each open list
    top: list[Node] = []
    items = top
    line, line_start = 1, 0
    pos = 0
    prev_end = -1  # offset just after the previous symbol (to spot '?' glued to it)
    for m in _TOKEN.finditer(text):
        start = m.start()
        nl = text.count("\n", pos, start)
        if nl:
            line += nl
            line_start = text.rindex("\n", pos, start) + 1
        pos = start
        col = start - line_start + 1
        comment, paren, symbol = m.groups()
        if symbol is not None:
            if symbol[0] == "?" and prev_end == start:
                warnings.append(PDDLWarning(f"no space before '{symbol.lower()}': read as a separate variable, "
                                            "as VAL and Fast Downward do", file=file, line=line, column=col))
            items.append(Sym(symbol.lower(), line, col))
            prev_end = m.end()
        elif paren == "(":
            stack.append((items, line, col))
            items = []
        elif paren == ")":
            if not stack:
                _check_balance(text, file)
                raise PDDLSyntaxError("unmatched ')'", file=file, line=line, column=col)  # pragma: no cover
            outer, ln, cl = stack.pop()
            outer.append(SList(tuple(items), ln, cl, line, col))
            items = outer
        else:
            comments.append(Comment(comment.rstrip(), line, col))
    if stack:
        _check_balance(text, file)
        _, ln, cl = stack[-1]  # pragma: no cover - _check_balance raises first
        raise PDDLSyntaxError("unclosed '(': missing ')' before the end of the file", file=file, line=ln, column=cl)
    if not top:
        raise PDDLSyntaxError("empty file: no PDDL definition", file=file, line=1, column=1)
    return Source(file, tuple(top), tuple(comments), tuple(warnings))


def parse_file(path: str | Path) -> Source:
    """Read and parse a PDDL file (raises InputError/PDDLSyntaxError)."""
    from domains.errors import InputError

    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise InputError(f"cannot read {str(p)!r}: {err.strerror or err}") from None
    return parse_text(decode(data, file=str(p)), file=str(p))
