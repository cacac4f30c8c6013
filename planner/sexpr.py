"""PDDL text -> s-expression tree with source positions and comments (lark LALR)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import lark

from domains.errors import PDDLSyntaxError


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
    """A parsed text: top-level nodes and every comment, in order."""

    file: str
    nodes: tuple[Node, ...]
    comments: tuple[Comment, ...] = field(default=())


@lru_cache(maxsize=1)
def _parser() -> lark.Lark:
    grammar = (Path(__file__).parent / "sexpr.lark").read_text(encoding="utf-8")
    return lark.Lark(grammar, parser="lalr", lexer="contextual", maybe_placeholders=False, start="start")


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
    (clearer than the outermost '(define' a parser would blame).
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
    _check_balance(text, file)
    try:
        tree = _parser().parse(text)
    except lark.exceptions.UnexpectedInput as err:  # balance was checked: only odd input gets here
        raise PDDLSyntaxError(
            "unexpected input", file=file, line=getattr(err, "line", 1) or 1, column=getattr(err, "column", 1) or 1
        ) from None
    comments: list[Comment] = []
    nodes = tuple(n for n in (_convert(child, comments) for child in tree.children) if n is not None)
    if not nodes:
        raise PDDLSyntaxError("empty file: no PDDL definition", file=file, line=1, column=1)
    return Source(file, nodes, tuple(sorted(comments, key=lambda c: (c.line, c.col))))


def _convert(item: lark.Tree | lark.Token, comments: list[Comment]) -> Node | None:
    if isinstance(item, lark.Token):
        if item.type == "COMMENT":
            comments.append(Comment(str(item).rstrip(), item.line or 1, item.column or 1))
            return None
        return Sym(str(item).lower(), item.line or 1, item.column or 1)
    lpar, *inner, rpar = item.children
    assert isinstance(lpar, lark.Token) and isinstance(rpar, lark.Token)
    kids = tuple(n for n in (_convert(c, comments) for c in inner) if n is not None)
    return SList(kids, lpar.line or 1, lpar.column or 1, rpar.line or 1, rpar.column or 1)


def parse_file(path: str | Path) -> Source:
    """Read and parse a PDDL file (raises InputError/PDDLSyntaxError)."""
    from domains.errors import InputError

    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise InputError(f"cannot read {str(p)!r}: {err.strerror or err}") from None
    return parse_text(decode(data, file=str(p)), file=str(p))
