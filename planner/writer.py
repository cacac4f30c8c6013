"""Model -> PDDL text (canonical layout of planner.fmt); used to hand compiled tasks to engines."""

from __future__ import annotations

from planner.fmt import format_tree
from planner.model import (
    Action,
    And,
    AndEffect,
    Atom,
    BinOp,
    Compare,
    Domain,
    Effect,
    FExp,
    ForallEffect,
    Formula,
    Imply,
    IsViolated,
    Not,
    Num,
    NumericEffect,
    NumericFact,
    NumExpr,
    Or,
    Preference,
    Problem,
    Quantified,
    Trajectory,
    Typed,
    When,
)
from planner.sexpr import Node, SList, Sym


def _s(text: str) -> Sym:
    return Sym(text, 0, 0)


def _l(*items: Node) -> SList:
    return SList(tuple(items), 0, 0, 0, 0)


def _num(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(v)


def typed_nodes(items: tuple[Typed, ...], *, typing: bool = True) -> list[Node]:
    """``a b - t c - (either u v)``: consecutive names of the same type share one '- type'."""
    out: list[Node] = []
    for i, t in enumerate(items):
        out.append(_s(t.name))
        last = i + 1 == len(items) or items[i + 1].types != t.types
        if typing and last and (t.types != ("object",) or any(x.types != ("object",) for x in items)):
            ty: Node = _s(t.types[0]) if len(t.types) == 1 else _l(_s("either"), *map(_s, t.types))
            out += [_s("-"), ty]
    return out


def formula_node(f: Formula) -> Node:
    """A formula as an s-expression."""
    if isinstance(f, Atom):
        return _l(_s(f.pred), *map(_s, f.args))
    if isinstance(f, Not):
        return _l(_s("not"), formula_node(f.arg))
    if isinstance(f, And):
        return _l(_s("and"), *map(formula_node, f.args))
    if isinstance(f, Or):
        return _l(_s("or"), *map(formula_node, f.args))
    if isinstance(f, Imply):
        return _l(_s("imply"), formula_node(f.left), formula_node(f.right))
    if isinstance(f, Quantified):
        return _l(_s(f.kind), _l(*typed_nodes(f.vars)), formula_node(f.body))
    if isinstance(f, Compare):
        return _l(_s(f.op), num_node(f.left), num_node(f.right))
    if isinstance(f, Preference):
        return _l(_s("preference"), *([_s(f.name)] if f.name else []), formula_node(f.body))
    if isinstance(f, Trajectory):
        head = [_s("at"), _s("end")] if f.op == "at-end" else [_s(f.op)]
        return _l(*head, *(_s(_num(t)) for t in f.times), *map(formula_node, f.args))
    raise TypeError(f"not a formula: {f!r}")


def num_node(e: NumExpr) -> Node:
    """A numeric expression as an s-expression."""
    if isinstance(e, Num):
        return _s(_num(e.value))
    if isinstance(e, FExp):
        return _s(e.name) if e.name == "total-time" and not e.args else _l(_s(e.name), *map(_s, e.args))
    if isinstance(e, BinOp):
        return _l(_s(e.op), *map(num_node, e.args))
    if isinstance(e, IsViolated):
        return _l(_s("is-violated"), _s(e.name))
    raise TypeError(f"not a numeric expression: {e!r}")


def effect_node(e: Effect) -> Node:
    """An effect as an s-expression."""
    if isinstance(e, (Atom, Not)):
        return formula_node(e)
    if isinstance(e, AndEffect):
        return _l(_s("and"), *map(effect_node, e.args))
    if isinstance(e, When):
        return _l(_s("when"), formula_node(e.cond), effect_node(e.effect))
    if isinstance(e, ForallEffect):
        return _l(_s("forall"), _l(*typed_nodes(e.vars)), effect_node(e.effect))
    if isinstance(e, NumericEffect):
        return _l(_s(e.op), num_node(e.fluent), num_node(e.value))
    raise TypeError(f"not an effect: {e!r}")


def _action(a: Action) -> Node:
    items: list[Node] = [_s(":action"), _s(a.name), _s(":parameters"), _l(*typed_nodes(a.params))]
    if a.precondition is not None:
        items += [_s(":precondition"), formula_node(a.precondition)]
    if a.effect is not None:
        items += [_s(":effect"), effect_node(a.effect)]
    return _l(*items)


def domain_node(d: Domain) -> Node:
    """A domain as one ``(define ...)`` s-expression."""
    items: list[Node] = [_s("define"), _l(_s("domain"), _s(d.name))]
    if d.requirements:
        items.append(_l(_s(":requirements"), *map(_s, d.requirements)))
    if d.types:
        items.append(_l(_s(":types"), *typed_nodes(d.types)))
    if d.constants:
        items.append(_l(_s(":constants"), *typed_nodes(d.constants)))
    items.append(_l(_s(":predicates"), *(_l(_s(p.name), *typed_nodes(p.params)) for p in d.predicates)))
    if d.functions:
        fs: list[Node] = [_s(":functions")]
        for f in d.functions:
            fs += [_l(_s(f.name), *typed_nodes(f.params)), _s("-"), _s(f.type)]
        items.append(_l(*fs))
    if d.constraints is not None:
        items.append(_l(_s(":constraints"), formula_node(d.constraints)))
    items += [_l(_s(":derived"), _l(_s(r.pred), *typed_nodes(r.params)), formula_node(r.body)) for r in d.derived]
    items += [_action(a) for a in d.actions]
    return _l(*items)


def problem_node(p: Problem) -> Node:
    """A problem as one ``(define ...)`` s-expression."""
    items: list[Node] = [_s("define"), _l(_s("problem"), _s(p.name)), _l(_s(":domain"), _s(p.domain))]
    if p.requirements:
        items.append(_l(_s(":requirements"), *map(_s, p.requirements)))
    if p.objects:
        items.append(_l(_s(":objects"), *typed_nodes(p.objects)))
    init: list[Node] = []
    for fact in p.init:
        if isinstance(fact, NumericFact):
            init.append(_l(_s("="), num_node(fact.fluent), _s(_num(fact.value))))
        else:
            init.append(formula_node(fact))
    items.append(_l(_s(":init"), *init))
    # a goal of preferences only leaves nothing hard: '(and)', since readers such as Fast
    # Downward's want a goal section
    items.append(_l(_s(":goal"), formula_node(p.goal if p.goal is not None else And(()))))
    if p.constraints is not None:
        items.append(_l(_s(":constraints"), formula_node(p.constraints)))
    if p.metric is not None:
        items.append(_l(_s(":metric"), _s(p.metric.direction), num_node(p.metric.expr)))
    return _l(*items)


def write_domain(d: Domain) -> str:
    """Canonical PDDL text of a domain."""
    return format_tree((domain_node(d),))


def write_problem(p: Problem) -> str:
    """Canonical PDDL text of a problem."""
    return format_tree((problem_node(p),))
