"""The typed PDDL 3.0 model: frozen dataclasses; positions are kept but never compared.

Terms are strings: variables start with ``?``, everything else is an object/constant name.
Formulas, effects and numeric expressions are small trees of the classes below.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Pos:
    """A source position (1-based line and column) of a node."""

    line: int
    col: int


def _pos() -> Pos | None:
    return field(default=None, compare=False, repr=False)  # type: ignore[return-value]


@dataclass(frozen=True)
class Typed:
    """A typed name (object, constant, parameter or variable); several types mean ``either``."""

    name: str
    types: tuple[str, ...] = ("object",)
    pos: Pos | None = _pos()


# ---------------------------------------------------------------- formulas (goal descriptions)
@dataclass(frozen=True)
class Atom:
    """``(pred t1 .. tn)``; ``pred == "="`` is equality."""

    pred: str
    args: tuple[str, ...]
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Not:
    """Negation."""

    arg: Formula
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class And:
    """Conjunction (``(and)`` is true)."""

    args: tuple[Formula, ...]
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Or:
    """Disjunction."""

    args: tuple[Formula, ...]
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Imply:
    """``(imply a b)``."""

    left: Formula
    right: Formula
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Quantified:
    """``(forall|exists (vars) body)``; ``kind`` is ``forall`` or ``exists``."""

    kind: str
    vars: tuple[Typed, ...]
    body: Formula
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Compare:
    """A numeric comparison ``(op a b)``, op in ``< <= = >= >``."""

    op: str
    left: NumExpr
    right: NumExpr
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Preference:
    """``(preference name body)`` (PDDL 3.0); unnamed preferences get name ``""``."""

    name: str
    body: Formula
    pos: Pos | None = _pos()


#: Trajectory operators -> (number of time arguments, number of formula arguments).
TRAJECTORY_OPS: dict[str, tuple[int, int]] = {
    "at-end": (0, 1),
    "always": (0, 1),
    "sometime": (0, 1),
    "within": (1, 1),
    "at-most-once": (0, 1),
    "sometime-after": (0, 2),
    "sometime-before": (0, 2),
    "always-within": (1, 2),
    "hold-during": (2, 1),
    "hold-after": (1, 1),
}


@dataclass(frozen=True)
class Trajectory:
    """A PDDL 3.0 trajectory constraint: ``op`` in TRAJECTORY_OPS (``at end`` is ``at-end``)."""

    op: str
    times: tuple[float, ...]
    args: tuple[Formula, ...]
    pos: Pos | None = _pos()


Formula = Atom | Not | And | Or | Imply | Quantified | Compare | Preference | Trajectory


def nnf(f: Formula, neg: bool = False) -> Formula:
    """Negation normal form of ``f`` (of ``not f`` with ``neg``): ``imply`` expanded, negations
    moved down through ``and``/``or`` and the quantifiers (which swap), ``not`` left only in
    front of the other nodes (atoms, comparisons, preferences, trajectory operators), which are
    kept whole. Positions are dropped on the nodes rebuilt."""
    if isinstance(f, Not):
        return nnf(f.arg, not neg)
    if isinstance(f, Imply):
        return nnf(Or((Not(f.left), f.right)), neg)
    if isinstance(f, (And, Or)):
        junctor = (Or if isinstance(f, And) else And) if neg else type(f)
        return junctor(tuple(nnf(g, neg) for g in f.args))
    if isinstance(f, Quantified):
        kind = ("exists" if f.kind == "forall" else "forall") if neg else f.kind
        return Quantified(kind, f.vars, nnf(f.body, neg))
    return Not(f) if neg else f


# ---------------------------------------------------------------- numeric expressions
@dataclass(frozen=True)
class Num:
    """A number."""

    value: float
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class FExp:
    """A function application ``(f t1 .. tn)`` (e.g. ``(total-cost)``), or ``total-time``."""

    name: str
    args: tuple[str, ...] = ()
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class BinOp:
    """``(op a b ...)`` with op in ``+ - * /``; unary ``-`` has one argument."""

    op: str
    args: tuple[NumExpr, ...]
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class IsViolated:
    """``(is-violated name)``: how many times preference ``name`` is violated."""

    name: str
    pos: Pos | None = _pos()


NumExpr = Num | FExp | BinOp | IsViolated


# ---------------------------------------------------------------- effects
@dataclass(frozen=True)
class When:
    """Conditional effect."""

    cond: Formula
    effect: Effect
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class ForallEffect:
    """Universal effect ``(forall (vars) effect)``."""

    vars: tuple[Typed, ...]
    effect: Effect
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class NumericEffect:
    """``(increase|decrease|assign|scale-up|scale-down (f ..) expr)``."""

    op: str
    fluent: FExp
    value: NumExpr
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class AndEffect:
    """Conjunction of effects; an ``Atom`` adds, ``Not(Atom)`` deletes."""

    args: tuple[Effect, ...]
    pos: Pos | None = _pos()


Effect = Atom | Not | AndEffect | When | ForallEffect | NumericEffect


# ---------------------------------------------------------------- definitions
@dataclass(frozen=True)
class Predicate:
    """A predicate declaration."""

    name: str
    params: tuple[Typed, ...]
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Function:
    """A numeric function declaration (``- number``)."""

    name: str
    params: tuple[Typed, ...]
    type: str = "number"
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Action:
    """An action schema; ``precondition``/``effect`` are None when absent."""

    name: str
    params: tuple[Typed, ...]
    precondition: Formula | None
    effect: Effect | None
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Derived:
    """A derived-predicate rule ``(:derived (pred ?x - t ..) body)`` (PDDL 2.2 axioms)."""

    pred: str
    params: tuple[Typed, ...]
    body: Formula
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Domain:
    """A PDDL domain.

    ``types`` lists each declared type with its parent(s) (``object`` at the root; a type
    declared under two parents is a subtype of both); ``derived`` holds the derived-predicate
    rules, several rules for one predicate meaning their disjunction.
    """

    name: str
    requirements: tuple[str, ...]
    types: tuple[Typed, ...]
    constants: tuple[Typed, ...]
    predicates: tuple[Predicate, ...]
    functions: tuple[Function, ...]
    actions: tuple[Action, ...]
    constraints: Formula | None = None
    pos: Pos | None = _pos()
    derived: tuple[Derived, ...] = ()

    def action(self, name: str) -> Action | None:
        """The action called ``name`` (lower case) or None."""
        return next((a for a in self.actions if a.name == name), None)


@dataclass(frozen=True)
class Metric:
    """``(:metric minimize|maximize expr)``."""

    direction: str
    expr: NumExpr
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class NumericFact:
    """An initial numeric value ``(= (f a ..) v)``."""

    fluent: FExp
    value: float
    pos: Pos | None = _pos()


@dataclass(frozen=True)
class Problem:
    """A PDDL problem."""

    name: str
    domain: str
    requirements: tuple[str, ...]
    objects: tuple[Typed, ...]
    init: tuple[Atom | NumericFact, ...]
    goal: Formula | None
    constraints: Formula | None = None
    metric: Metric | None = None
    pos: Pos | None = _pos()
    domain_pos: Pos | None = _pos()  # where the '(:domain NAME)' name is
