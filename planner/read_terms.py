"""The inner PDDL syntax: typed lists, formulas (PDDL 3.0 preferences and trajectory operators),
numeric expressions and effects, read from s-expressions with every error located."""

from __future__ import annotations

import re

from domains.errors import PDDLError, PDDLSyntaxError
from planner.model import (
    TRAJECTORY_OPS,
    And,
    AndEffect,
    Atom,
    BinOp,
    Compare,
    Effect,
    FExp,
    ForallEffect,
    Formula,
    Imply,
    IsViolated,
    Not,
    Num,
    NumericEffect,
    NumExpr,
    Or,
    Pos,
    Preference,
    Quantified,
    Trajectory,
    Typed,
    When,
)
from planner.sexpr import Node, SList, Source, Sym

NAME_RE = re.compile(r"^[a-z][a-z0-9_\-]*$")
VAR_RE = re.compile(r"^\?[a-z][a-z0-9_\-]*$")
NUMBER_RE = re.compile(r"^-?\d+(\.\d+)?$")
NUMERIC_EFFECTS = ("increase", "decrease", "assign", "scale-up", "scale-down")
COMPARISONS = ("<", "<=", "=", ">=", ">")

#: Non-PDDL words people write (paper Fig. 10's ``before``) -> the PDDL 3.0 operator meant.
_HINTS = {
    "before": "sometime-before",
    "after": "sometime-after",
    "eventually": "sometime",
    "at-end": "at end",
    "atmostonce": "at-most-once",
}


def position(node: Node) -> Pos:
    """The position of a node."""
    return Pos(node.line, node.col)


class TermReader:
    """Reads names, typed lists, formulas, numeric expressions and effects; ``errors`` collects
    what it could not read (the definitions are read by ``planner.reader``)."""

    def __init__(self, source: Source) -> None:
        self.file = source.file
        self.source = source
        self.errors: list[PDDLError] = []

    # ---------------------------------------------------------------- errors
    def err(self, node: Node | Pos, message: str) -> None:
        line, col = (node.line, node.col)
        self.errors.append(PDDLSyntaxError(message, file=self.file, line=line, column=col))

    def name(self, node: Node, what: str) -> str | None:
        if not isinstance(node, Sym):
            self.err(node, f"expected {what} name, got a list")
            return None
        if not NAME_RE.match(node.text):
            self.err(node, f"invalid {what} name {node.text!r}")
            return None
        return node.text

    # ---------------------------------------------------------------- typed lists
    def typed_list(self, items: tuple[Node, ...], what: str, *, variables: bool) -> list[Typed]:
        out: list[Typed] = []
        pending: list[Sym] = []
        i = 0
        while i < len(items):
            node = items[i]
            if isinstance(node, Sym) and node.text == "-":
                if i + 1 >= len(items):
                    self.err(node, "expected a type after '-'")
                    break
                types = self.type_ref(items[i + 1])
                if not pending:
                    self.err(node, f"'-' with no {what} before it")
                for p in pending:
                    out.append(Typed(p.text, types, position(p)))
                pending = []
                i += 2
                continue
            if not isinstance(node, Sym):
                self.err(node, f"expected a {what} name, got a list")
            elif variables and not VAR_RE.match(node.text):
                self.err(node, f"expected a variable like '?x', got {node.text!r}")
            elif not variables and not NAME_RE.match(node.text):
                self.err(node, f"invalid {what} name {node.text!r}")
            else:
                pending.append(node)
            i += 1
        out.extend(Typed(p.text, ("object",), position(p)) for p in pending)
        return out

    def type_ref(self, node: Node) -> tuple[str, ...]:
        if isinstance(node, Sym):
            return (node.text,) if NAME_RE.match(node.text) else self._bad_type(node)
        if node.items and is_word(node.items[0], "either") and len(node.items) > 1:
            names = [self.name(n, "type") for n in node.items[1:]]
            return tuple(n for n in names if n) or ("object",)
        self.err(node, "expected a type name or '(either t1 t2 ...)'")
        return ("object",)

    def _bad_type(self, node: Sym) -> tuple[str, ...]:
        self.err(node, f"invalid type name {node.text!r}")
        return ("object",)

    # ---------------------------------------------------------------- formulas
    def formula(self, node: Node, *, prefs: bool, traj: bool) -> Formula | None:
        if isinstance(node, Sym):
            self.err(node, f"expected a formula in parentheses, got {node.text!r}")
            return None
        if not node.items:
            return And((), position(node))  # '()' is the empty conjunction, as VAL and FD read it
        head = node.items[0]
        if not isinstance(head, Sym):
            self.err(node, "expected a predicate or connective, got a list")
            return None
        word, args, pos = head.text, node.items[1:], position(node)
        if word == "and":
            parts = [self.formula(a, prefs=prefs, traj=traj) for a in args]
            return And(tuple(p for p in parts if p is not None), pos)
        if word == "or":
            parts = [self.formula(a, prefs=False, traj=False) for a in args]
            return Or(tuple(p for p in parts if p is not None), pos)
        if word == "not":
            if len(args) != 1:
                self.err(node, f"'not' takes 1 formula, got {len(args)}")
                return None
            inner = self.formula(args[0], prefs=False, traj=False)
            return Not(inner, pos) if inner is not None else None
        if word == "imply":
            if len(args) != 2:
                self.err(node, f"'imply' takes 2 formulas, got {len(args)}")
                return None
            a, b = (self.formula(x, prefs=False, traj=False) for x in args)
            return Imply(a, b, pos) if a is not None and b is not None else None
        if word in ("forall", "exists"):
            if len(args) != 2 or not isinstance(args[0], SList):
                self.err(node, f"'{word}' takes '(?vars ...)' and a formula")
                return None
            variables = self.typed_list(args[0].items, "variable", variables=True)
            inner = self.formula(args[1], prefs=prefs and word == "forall", traj=traj and word == "forall")
            return Quantified(word, tuple(variables), inner, pos) if inner is not None else None
        if word == "preference":
            if not prefs:
                self.err(node, "a preference is allowed only at the top of a goal, constraint or precondition")
                return None
            if len(args) == 2:
                pname = self.name(args[0], "preference")
                body_node = args[1]
            elif len(args) == 1:
                pname, body_node = "", args[0]
            else:
                self.err(node, "'preference' takes an optional name and a formula")
                return None
            body = self.formula(body_node, prefs=False, traj=traj)
            return Preference(pname or "", body, pos) if body is not None else None
        if word == "at" and args and is_word(args[0], "end"):
            word, args = "at-end", args[1:]
        if word in TRAJECTORY_OPS:
            return self.trajectory(word, node, args, pos, traj)
        # where a trajectory constraint is expected, Fig. 10's `before` is a misspelt operator;
        # elsewhere a predicate may be called 'before' (the checker says if it is undeclared)
        if word in _HINTS and traj:
            self.err(node, f"'{word}' is not PDDL 3.0; did you mean '{_HINTS[word]}'?")
            return None
        if word in COMPARISONS and (word != "=" or any(isinstance(a, SList) for a in args) or mentions_number(args)):
            if len(args) != 2:
                self.err(node, f"'{word}' takes 2 arguments, got {len(args)}")
                return None
            left, right = (self.num_expr(a) for a in args)
            return Compare(word, left, right, pos) if left is not None and right is not None else None
        return self.atom(node)

    def trajectory(self, op: str, head: SList, args: tuple[Node, ...], pos: Pos, traj: bool) -> Formula | None:
        shown = "at end" if op == "at-end" else op
        if not traj:
            self.err(head, f"'{shown}' is a trajectory constraint: allowed only in ':constraints'")
            return None
        n_times, n_forms = TRAJECTORY_OPS[op]
        if len(args) != n_times + n_forms:
            self.err(head, f"'{shown}' takes {n_times + n_forms} arguments, got {len(args)}")
            return None
        times: list[float] = []
        for t in args[:n_times]:
            if isinstance(t, Sym) and NUMBER_RE.match(t.text):
                times.append(float(t.text))
            else:
                self.err(t, f"'{shown}' expects a number here")
                return None
        forms = [self.formula(a, prefs=False, traj=False) for a in args[n_times:]]
        if any(f is None for f in forms):
            return None
        return Trajectory(op, tuple(times), tuple(f for f in forms if f is not None), pos)

    def atom(self, node: SList) -> Atom | None:
        head = node.items[0]
        assert isinstance(head, Sym)
        if head.text != "=" and not NAME_RE.match(head.text):
            self.err(head, f"invalid predicate name {head.text!r}")
            return None
        terms: list[str] = []
        for t in node.items[1:]:
            if not isinstance(t, Sym):
                self.err(t, f"expected a term (object or ?variable) in '({head.text} ...)', got a list")
                return None
            if not (VAR_RE.match(t.text) or NAME_RE.match(t.text)):
                self.err(t, f"invalid term {t.text!r}")
                return None
            terms.append(t.text)
        return Atom(head.text, tuple(terms), position(node))

    # ---------------------------------------------------------------- numbers
    def num_expr(self, node: Node) -> NumExpr | None:
        if isinstance(node, Sym):
            if NUMBER_RE.match(node.text):
                return Num(float(node.text), position(node))
            if NAME_RE.match(node.text):
                return FExp(node.text, (), position(node))
            self.err(node, f"expected a number or numeric expression, got {node.text!r}")
            return None
        if not node.items or not isinstance(node.items[0], Sym):
            self.err(node, "expected a numeric expression")
            return None
        word, args = node.items[0].text, node.items[1:]
        if word in ("+", "-", "*", "/"):
            if not args or (word != "-" and len(args) < 2):
                self.err(node.items[0], f"'{word}' needs {'1 or more' if word == '-' else '2 or more'} arguments")
                return None
            parts = [self.num_expr(a) for a in args]
            return BinOp(word, tuple(p for p in parts if p is not None), position(node)) if all(parts) else None
        if word == "is-violated":
            if len(args) != 1:
                self.err(node.items[0], "'is-violated' takes one preference name")
                return None
            pname = self.name(args[0], "preference")
            return IsViolated(pname, position(node)) if pname else None
        fluent = self.atom(node)
        return FExp(fluent.pred, fluent.args, position(node)) if fluent else None

    # ---------------------------------------------------------------- effects
    def effect(self, node: Node) -> Effect | None:
        if isinstance(node, Sym):
            self.err(node, f"expected an effect in parentheses, got {node.text!r}")
            return None
        if not node.items:
            return AndEffect((), position(node))
        head = node.items[0]
        if not isinstance(head, Sym):
            self.err(node, "expected a predicate or 'and', 'not', 'forall', 'when', 'increase', got a list")
            return None
        word, args, pos = head.text, node.items[1:], position(node)
        if word == "and":
            parts = [self.effect(a) for a in args]
            return AndEffect(tuple(p for p in parts if p is not None), pos)
        if word == "not":
            if len(args) != 1 or not isinstance(args[0], SList) or not args[0].items:
                self.err(node, "'not' in an effect takes one atom")
                return None
            inner = self.atom(args[0]) if isinstance(args[0].items[0], Sym) else None
            if inner is None and isinstance(args[0].items[0], SList):
                self.err(args[0], "expected an atom after 'not'")
            return Not(inner, pos) if inner is not None else None
        if word == "forall":
            if len(args) != 2 or not isinstance(args[0], SList):
                self.err(node, "'forall' effect takes '(?vars ...)' and an effect")
                return None
            variables = self.typed_list(args[0].items, "variable", variables=True)
            inner_eff = self.effect(args[1])
            return ForallEffect(tuple(variables), inner_eff, pos) if inner_eff is not None else None
        if word == "when":
            if len(args) != 2:
                self.err(node, "'when' takes a condition and an effect")
                return None
            cond = self.formula(args[0], prefs=False, traj=False)
            inner_eff = self.effect(args[1])
            return When(cond, inner_eff, pos) if cond is not None and inner_eff is not None else None
        if word in NUMERIC_EFFECTS:
            if len(args) != 2 or not isinstance(args[0], SList):
                self.err(node, f"'{word}' takes a function '(f ...)' and a value")
                return None
            fluent = self.num_expr(args[0])
            value = self.num_expr(args[1])
            if isinstance(fluent, FExp) and value is not None:
                return NumericEffect(word, fluent, value, pos)
            return None
        if word in ("or", "imply", "exists", "preference") or word in TRAJECTORY_OPS:
            self.err(node, f"'{word}' is not allowed in an effect")
            return None
        return self.atom(node)

def is_word(node: Node, word: str) -> bool:
    """Whether ``node`` is the symbol ``word``."""
    return isinstance(node, Sym) and node.text == word


def mentions_number(args: tuple[Node, ...]) -> bool:
    """Whether one of ``args`` is a number."""
    return any(isinstance(a, Sym) and NUMBER_RE.match(a.text) for a in args)
