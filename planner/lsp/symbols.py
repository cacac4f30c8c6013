"""Names in PDDL s-expressions: where each predicate, function, action, type, object, variable,
requirement and preference is declared and used (positions as the nodes carry them).

Built on planner.sexpr's positioned nodes, one define item (section) at a time, so that
planner.lsp.document can cache the occurrences of a section with its parse.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.model import TRAJECTORY_OPS
from planner.sexpr import Node, SList, Sym

_CONNECTIVES = {"and", "or", "not", "imply"}
_QUANTIFIERS = {"forall", "exists"}
_NUMERIC_EFFECTS = {"increase", "decrease", "assign", "scale-up", "scale-down"}
_COMPARISONS = {"<", "<=", ">", ">="}
_ARITHMETIC = {"+", "-", "*", "/"}
_TYPED_SECTIONS = {":types": "type", ":constants": "object", ":objects": "object"}
_FORMULA_SECTIONS = {":goal", ":constraints", ":precondition", ":effect"}

#: Kinds a rename may change (variables and requirements are not renamed across files).
RENAMABLE = {"predicate", "function", "action", "type", "object"}


@dataclass(frozen=True, slots=True)
class Occurrence:
    """One appearance of a name: ``decl`` for its declaration; ``scope`` for variables (the
    positions of the enclosing declaring lists, outermost first); ``detail`` for declarations
    of typed names (their type as written)."""

    kind: str
    name: str
    line: int
    col: int
    decl: bool = False
    scope: tuple[tuple[int, int], ...] = ()
    detail: str = ""

    def covers(self, line: int, col: int) -> bool:
        """Whether the position falls on this name."""
        return line == self.line and self.col <= col < self.col + len(self.name)


def occurrences(node: Node) -> list[Occurrence]:
    """Every name occurrence of one item of a define list (a section or the header)."""
    out: list[Occurrence] = []
    if not isinstance(node, SList) or not node.items or not isinstance(node.items[0], Sym):
        return out
    head, rest = node.items[0].text, node.items[1:]
    if head in ("domain", "problem") and rest and isinstance(rest[0], Sym):
        if head == "domain":
            out.append(Occurrence("domain", rest[0].text, rest[0].line, rest[0].col, decl=True))
    elif head == ":domain" and rest and isinstance(rest[0], Sym):
        out.append(Occurrence("domain", rest[0].text, rest[0].line, rest[0].col))
    elif head == ":requirements":
        out += [Occurrence("requirement", r.text, r.line, r.col) for r in rest if isinstance(r, Sym)]
    elif head in _TYPED_SECTIONS:
        _typed(rest, _TYPED_SECTIONS[head], (), out)
    elif head == ":predicates":
        for p in rest:
            _declaration(p, "predicate", out)
    elif head == ":functions":
        for f in rest:
            if isinstance(f, SList):
                _declaration(f, "function", out)
    elif head == ":action":
        _action(node, out)
    elif head == ":derived" and rest and isinstance(rest[0], SList) and rest[0].items:
        scope = ((node.line, node.col),)
        first = rest[0].items[0]
        if isinstance(first, Sym):
            out.append(Occurrence("predicate", first.text, first.line, first.col))
        _typed(rest[0].items[1:], "variable", scope, out)
        for f in rest[1:]:
            _formula(f, scope, out)
    elif head == ":init":
        for fact in rest:
            _formula(fact, (), out)
    elif head in _FORMULA_SECTIONS:
        for f in rest:
            _formula(f, (), out)
    elif head == ":metric":
        for e in rest[1:]:
            _numeric(e, (), out)
    return out


def _declaration(node: Node, kind: str, out: list[Occurrence]) -> None:
    if not isinstance(node, SList) or not node.items or not isinstance(node.items[0], Sym):
        return
    name = node.items[0]
    params = _typed(node.items[1:], "variable", ((node.line, node.col),), out)
    out.insert(len(out) - params, Occurrence(kind, name.text, name.line, name.col, decl=True,
                                            detail=_signature(node)))


def _signature(node: SList) -> str:
    return "(" + " ".join(_flat(x) for x in node.items) + ")"


def _flat(n: Node) -> str:
    return n.text if isinstance(n, Sym) else "(" + " ".join(_flat(x) for x in n.items) + ")"


def _typed(items: tuple[Node, ...], kind: str, scope: tuple[tuple[int, int], ...], out: list[Occurrence]) -> int:
    """Declarations of a typed list (``a b - t``); returns how many occurrences it added."""
    start = len(out)
    pending: list[Sym] = []
    i = 0
    while i < len(items):
        x = items[i]
        if isinstance(x, Sym) and x.text == "-" and i + 1 < len(items):
            t = items[i + 1]
            types = [t] if isinstance(t, Sym) else [y for y in t.items[1:] if isinstance(y, Sym)]
            shown = _flat(t)
            out += [Occurrence(kind, p.text, p.line, p.col, decl=True, scope=scope, detail=shown) for p in pending]
            out += [Occurrence("type", y.text, y.line, y.col) for y in types if y.text != "number"]
            pending = []
            i += 2
            continue
        if isinstance(x, Sym):
            pending.append(x)
        i += 1
    out += [Occurrence(kind, p.text, p.line, p.col, decl=True, scope=scope, detail="object") for p in pending]
    return len(out) - start


def _action(node: SList, out: list[Occurrence]) -> None:
    items = node.items
    scope = ((node.line, node.col),)
    if len(items) > 1 and isinstance(items[1], Sym):
        out.append(Occurrence("action", items[1].text, items[1].line, items[1].col, decl=True))
    i = 2
    while i + 1 < len(items):
        key, value = items[i], items[i + 1]
        if isinstance(key, Sym) and key.text == ":parameters" and isinstance(value, SList):
            _typed(value.items, "variable", scope, out)
        elif isinstance(key, Sym) and key.text in _FORMULA_SECTIONS:
            _formula(value, scope, out)
        i += 2


def _term(t: Node, scope: tuple[tuple[int, int], ...], out: list[Occurrence]) -> None:
    if isinstance(t, Sym):
        if t.text.startswith("?"):
            out.append(Occurrence("variable", t.text, t.line, t.col, scope=scope))
        elif not _number(t.text):
            out.append(Occurrence("object", t.text, t.line, t.col))
    else:
        _formula(t, scope, out)


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _formula(node: Node, scope: tuple[tuple[int, int], ...], out: list[Occurrence]) -> None:
    if not isinstance(node, SList) or not node.items:
        return
    head, args = node.items[0], node.items[1:]
    if not isinstance(head, Sym):
        for a in node.items:
            _formula(a, scope, out)
        return
    word = head.text
    if word in _CONNECTIVES or word == "when":
        for a in args:
            _formula(a, scope, out)
    elif word in _QUANTIFIERS and args and isinstance(args[0], SList):
        inner = scope + ((node.line, node.col),)
        _typed(args[0].items, "variable", inner, out)
        for a in args[1:]:
            _formula(a, inner, out)
    elif word == "preference":
        if args and isinstance(args[0], Sym):
            out.append(Occurrence("preference", args[0].text, args[0].line, args[0].col, decl=True))
        for a in args:
            _formula(a, scope, out)
    elif word in TRAJECTORY_OPS or (word == "at" and args and isinstance(args[0], Sym)
                                    and (args[0].text == "end" or _number(args[0].text))):
        for a in args:
            _formula(a, scope, out)
    elif word in _NUMERIC_EFFECTS or word in _COMPARISONS or (word == "=" and any(isinstance(a, SList) for a in args)):
        for a in args:
            _numeric(a, scope, out)
    elif word == "=":
        for a in args:
            _term(a, scope, out)
    else:
        out.append(Occurrence("predicate", word, head.line, head.col))
        for a in args:
            _term(a, scope, out)


def _numeric(node: Node, scope: tuple[tuple[int, int], ...], out: list[Occurrence]) -> None:
    if isinstance(node, Sym):
        if not _number(node.text) and not node.text.startswith("?"):
            out.append(Occurrence("function", node.text, node.line, node.col))
        return
    if not node.items or not isinstance(node.items[0], Sym):
        return
    word = node.items[0].text
    if word in _ARITHMETIC:
        for a in node.items[1:]:
            _numeric(a, scope, out)
    elif word == "is-violated":
        out += [Occurrence("preference", a.text, a.line, a.col) for a in node.items[1:2] if isinstance(a, Sym)]
    else:
        out.append(Occurrence("function", word, node.items[0].line, node.items[0].col))
        for a in node.items[1:]:
            _term(a, scope, out)


def resolve_variable(ref: Occurrence, candidates: list[Occurrence]) -> Occurrence | None:
    """The declaration of a variable reference: the innermost enclosing scope that declares it."""
    best: Occurrence | None = None
    for d in candidates:
        if d.kind == "variable" and d.decl and d.name == ref.name and d.scope and d.scope[-1] in ref.scope:
            if best is None or ref.scope.index(d.scope[-1]) > ref.scope.index(best.scope[-1]):
                best = d
    return best
