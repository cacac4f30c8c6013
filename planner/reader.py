"""S-expressions -> typed PDDL 3.0 model, collecting every structural error with its position."""

from __future__ import annotations

import re
from pathlib import Path

from domains.errors import PDDLError, PDDLErrors, PDDLSyntaxError
from planner.model import (
    TRAJECTORY_OPS,
    Action,
    And,
    AndEffect,
    Atom,
    BinOp,
    Compare,
    Derived,
    Domain,
    Effect,
    FExp,
    ForallEffect,
    Formula,
    Function,
    Imply,
    IsViolated,
    Metric,
    Not,
    Num,
    NumericEffect,
    NumericFact,
    NumExpr,
    Or,
    Pos,
    Predicate,
    Preference,
    Problem,
    Quantified,
    Trajectory,
    Typed,
    When,
)
from planner.sexpr import Node, SList, Source, Sym, decode, parse_text

_NAME = re.compile(r"^[a-z][a-z0-9_\-]*$")
_VAR = re.compile(r"^\?[a-z][a-z0-9_\-]*$")
_NUMBER = re.compile(r"^-?\d+(\.\d+)?$")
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


def _pos(node: Node) -> Pos:
    return Pos(node.line, node.col)


class _Reader:
    """One pass over a Source; ``errors`` collects what it could not read."""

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
        if not _NAME.match(node.text):
            self.err(node, f"invalid {what} name {node.text!r}")
            return None
        return node.text

    # ---------------------------------------------------------------- top level
    def header(self) -> tuple[str, str, SList] | None:
        """('domain'|'problem', name, define-list) of the single top-level definition."""
        nodes = self.source.nodes
        top = nodes[0]
        if not isinstance(top, SList) or not top.items or not _is(top.items[0], "define"):
            self.err(top, "expected '(define (domain NAME) ...)' or '(define (problem NAME) ...)'")
            return None
        for extra in nodes[1:]:
            self.err(extra, "text after the end of the definition")
        if len(top.items) < 2 or not isinstance(top.items[1], SList) or len(top.items[1].items) != 2:
            self.err(top.items[1] if len(top.items) > 1 else top, "expected '(domain NAME)' or '(problem NAME)'")
            return None
        kind_node, name_node = top.items[1].items
        if not (_is(kind_node, "domain") or _is(kind_node, "problem")):
            self.err(kind_node, "expected 'domain' or 'problem' after 'define'")
            return None
        assert isinstance(kind_node, Sym)
        name = self.name(name_node, kind_node.text)
        return kind_node.text, name or "?", top

    def sections(self, top: SList) -> list[tuple[str, SList]]:
        out: list[tuple[str, SList]] = []
        for node in top.items[2:]:
            if not isinstance(node, SList) or not node.items or not isinstance(node.items[0], Sym):
                self.err(node, "expected a section such as '(:requirements ...)'")
                continue
            head = node.items[0]
            assert isinstance(head, Sym)
            if head.text == ":" and len(node.items) > 1 and isinstance(node.items[1], Sym):
                word = node.items[1].text
                self.err(node, f"'(: {word}' is not PDDL: write '(:{word} ...)' with no space after the colon")
                continue
            if not head.text.startswith(":"):
                self.err(node, f"expected a section keyword such as ':{head.text}', got {head.text!r}")
                continue
            out.append((head.text, node))
        return out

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
                    out.append(Typed(p.text, types, _pos(p)))
                pending = []
                i += 2
                continue
            if not isinstance(node, Sym):
                self.err(node, f"expected a {what} name, got a list")
            elif variables and not _VAR.match(node.text):
                self.err(node, f"expected a variable like '?x', got {node.text!r}")
            elif not variables and not _NAME.match(node.text):
                self.err(node, f"invalid {what} name {node.text!r}")
            else:
                pending.append(node)
            i += 1
        out.extend(Typed(p.text, ("object",), _pos(p)) for p in pending)
        return out

    def type_ref(self, node: Node) -> tuple[str, ...]:
        if isinstance(node, Sym):
            return (node.text,) if _NAME.match(node.text) else self._bad_type(node)
        if node.items and _is(node.items[0], "either") and len(node.items) > 1:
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
            return And((), _pos(node))  # '()' is the empty conjunction, as VAL and FD read it
        head = node.items[0]
        if not isinstance(head, Sym):
            self.err(node, "expected a predicate or connective, got a list")
            return None
        word, args, pos = head.text, node.items[1:], _pos(node)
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
        if word == "at" and args and _is(args[0], "end"):
            word, args = "at-end", args[1:]
        if word in TRAJECTORY_OPS:
            return self.trajectory(word, node, args, pos, traj)
        # where a trajectory constraint is expected, Fig. 10's `before` is a misspelt operator;
        # elsewhere a predicate may be called 'before' (the checker says if it is undeclared)
        if word in _HINTS and traj:
            self.err(node, f"'{word}' is not PDDL 3.0; did you mean '{_HINTS[word]}'?")
            return None
        if word in COMPARISONS and (word != "=" or any(isinstance(a, SList) for a in args) or _numbers(args)):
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
            if isinstance(t, Sym) and _NUMBER.match(t.text):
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
        if head.text != "=" and not _NAME.match(head.text):
            self.err(head, f"invalid predicate name {head.text!r}")
            return None
        terms: list[str] = []
        for t in node.items[1:]:
            if not isinstance(t, Sym):
                self.err(t, f"expected a term (object or ?variable) in '({head.text} ...)', got a list")
                return None
            if not (_VAR.match(t.text) or _NAME.match(t.text)):
                self.err(t, f"invalid term {t.text!r}")
                return None
            terms.append(t.text)
        return Atom(head.text, tuple(terms), _pos(node))

    # ---------------------------------------------------------------- numbers
    def num_expr(self, node: Node) -> NumExpr | None:
        if isinstance(node, Sym):
            if _NUMBER.match(node.text):
                return Num(float(node.text), _pos(node))
            if _NAME.match(node.text):
                return FExp(node.text, (), _pos(node))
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
            return BinOp(word, tuple(p for p in parts if p is not None), _pos(node)) if all(parts) else None
        if word == "is-violated":
            if len(args) != 1:
                self.err(node.items[0], "'is-violated' takes one preference name")
                return None
            pname = self.name(args[0], "preference")
            return IsViolated(pname, _pos(node)) if pname else None
        fluent = self.atom(node)
        return FExp(fluent.pred, fluent.args, _pos(node)) if fluent else None

    # ---------------------------------------------------------------- effects
    def effect(self, node: Node) -> Effect | None:
        if isinstance(node, Sym):
            self.err(node, f"expected an effect in parentheses, got {node.text!r}")
            return None
        if not node.items:
            return AndEffect((), _pos(node))
        head = node.items[0]
        if not isinstance(head, Sym):
            self.err(node, "expected a predicate or 'and', 'not', 'forall', 'when', 'increase', got a list")
            return None
        word, args, pos = head.text, node.items[1:], _pos(node)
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

    # ---------------------------------------------------------------- domain
    def domain(self, name: str, top: SList) -> Domain:
        reqs: list[str] = []
        types: list[Typed] = []
        constants: list[Typed] = []
        predicates: list[Predicate] = []
        functions: list[Function] = []
        actions: list[Action] = []
        derived: list[Derived] = []
        constraints: Formula | None = None
        for key, node in self.sections(top):
            body = node.items[1:]
            if key == ":requirements":
                reqs += self.requirements(body)
            elif key == ":types":
                types += self.typed_list(body, "type", variables=False)
            elif key == ":constants":
                constants += self.typed_list(body, "constant", variables=False)
            elif key == ":predicates":
                predicates += [p for p in (self.predicate(b) for b in body) if p]
            elif key == ":functions":
                functions += self.functions(body)
            elif key == ":constraints":
                constraints = self.constraints(node)
            elif key == ":action":
                act = self.action(node)
                if act:
                    actions.append(act)
            elif key == ":derived":
                rule = self.derived(node)
                if rule:
                    derived.append(rule)
            elif key in (":durative-action", ":process", ":event"):
                self.err(node, f"'{key}' is not supported (PAD reads sequential PDDL 3.0)")
            elif key in (":domain", ":objects", ":init", ":goal", ":metric"):
                self.err(node, f"'{key}' belongs in a problem, not a domain")
            else:
                self.err(node, f"unknown domain section '{key}'")
        return Domain(
            name, tuple(reqs), tuple(types), tuple(constants), tuple(predicates), tuple(functions),
            tuple(actions), constraints, _pos(top), tuple(derived),
        )

    def derived(self, node: SList) -> Derived | None:
        """``(:derived (pred ?x - t ...) formula)``."""
        if len(node.items) != 3 or not isinstance(node.items[1], SList) or not node.items[1].items:
            self.err(node, "expected '(:derived (NAME ?x - type ...) FORMULA)'")
            return None
        head = node.items[1]
        pname = self.name(head.items[0], "derived predicate")
        params = self.typed_list(head.items[1:], "variable", variables=True)
        body = self.formula(node.items[2], prefs=False, traj=False)
        if pname is None or body is None:
            return None
        return Derived(pname, tuple(params), body, _pos(head))

    def requirements(self, body: tuple[Node, ...]) -> list[str]:
        out = []
        from planner.check import REQUIREMENTS

        for r in body:
            if isinstance(r, Sym) and r.text in REQUIREMENTS:
                out.append(r.text)
            elif isinstance(r, Sym) and r.text.startswith(":") and len(r.text) > 1:
                self.err(r, f"unknown requirement '{r.text}'; known: {', '.join(sorted(REQUIREMENTS))}")
            else:
                self.err(r, "expected a requirement such as ':strips'")
        return out

    def predicate(self, node: Node) -> Predicate | None:
        if not isinstance(node, SList) or not node.items:
            self.err(node, "expected a predicate declaration '(name ?x - type ...)'")
            return None
        pname = self.name(node.items[0], "predicate")
        params = self.typed_list(node.items[1:], "variable", variables=True)
        return Predicate(pname, tuple(params), _pos(node)) if pname else None

    def functions(self, body: tuple[Node, ...]) -> list[Function]:
        out: list[Function] = []
        i = 0
        while i < len(body):
            node = body[i]
            ftype = "number"
            if i + 1 < len(body) and _is(body[i + 1], "-"):  # '(f ?x) - number'
                t = body[i + 2] if i + 2 < len(body) else body[i + 1]
                ftype = t.text if isinstance(t, Sym) else "?"
                if ftype != "number":
                    self.err(t, f"only numeric functions ('- number') are supported, got {ftype!r}")
                i += 3
            else:
                i += 1
            if not isinstance(node, SList) or not node.items:
                self.err(node, "expected a function declaration '(name ?x - type ...)'")
                continue
            fname = self.name(node.items[0], "function")
            params = self.typed_list(node.items[1:], "variable", variables=True)
            if fname:
                out.append(Function(fname, tuple(params), "number", _pos(node)))
        return out

    def constraints(self, node: SList) -> Formula | None:
        if len(node.items) != 2:
            self.err(node.items[0], "':constraints' takes one formula")
            return None
        return self.formula(node.items[1], prefs=True, traj=True)

    def action(self, node: SList) -> Action | None:
        items = node.items
        if len(items) < 2:
            self.err(node, "expected '(:action NAME :parameters (...) :precondition ... :effect ...)'")
            return None
        aname = self.name(items[1], "action")
        fields: dict[str, Node] = {}
        i = 2
        while i < len(items):
            key = items[i]
            if not isinstance(key, Sym) or key.text not in (":parameters", ":precondition", ":effect"):
                self.err(key, "expected ':parameters', ':precondition' or ':effect'")
                i += 1
                continue
            if i + 1 >= len(items):
                self.err(key, f"'{key.text}' has no value")
                break
            if key.text in fields:
                self.err(key, f"'{key.text}' given twice")
            fields[key.text] = items[i + 1]
            i += 2
        params: list[Typed] = []
        if ":parameters" in fields:
            pnode = fields[":parameters"]
            if isinstance(pnode, SList):
                params = self.typed_list(pnode.items, "parameter", variables=True)
            else:
                self.err(pnode, "':parameters' takes a list '(?x - type ...)'")
        pre = self.formula(fields[":precondition"], prefs=True, traj=False) if ":precondition" in fields else None
        eff = self.effect(fields[":effect"]) if ":effect" in fields else None
        return Action(aname, tuple(params), pre, eff, _pos(node)) if aname else None

    # ---------------------------------------------------------------- problem
    def problem(self, name: str, top: SList) -> Problem:
        domain_name = "?"
        reqs: list[str] = []
        objects: list[Typed] = []
        init: list[Atom | NumericFact] = []
        goal: Formula | None = None
        constraints: Formula | None = None
        metric: Metric | None = None
        domain_pos: Pos | None = None
        seen_domain = False
        for key, node in self.sections(top):
            body = node.items[1:]
            if key == ":domain":
                seen_domain = True
                if len(body) != 1:
                    self.err(node, "expected '(:domain NAME)'")
                else:
                    domain_name = self.name(body[0], "domain") or "?"
                    domain_pos = _pos(body[0])
            elif key == ":requirements":
                reqs += self.requirements(body)
            elif key == ":objects":
                objects += self.typed_list(body, "object", variables=False)
            elif key == ":init":
                init += [f for f in (self.init_fact(b) for b in body) if f is not None]
            elif key == ":goal":
                if len(body) != 1:
                    self.err(node.items[0], "':goal' takes one formula")
                else:
                    goal = self.formula(body[0], prefs=True, traj=False)
            elif key == ":constraints":
                constraints = self.constraints(node)
            elif key == ":metric":
                if len(body) != 2 or not isinstance(body[0], Sym) or body[0].text not in ("minimize", "maximize"):
                    self.err(node.items[0], "expected '(:metric minimize|maximize EXPR)'")
                else:
                    expr = self.num_expr(body[1])
                    if expr is not None:
                        metric = Metric(body[0].text, expr, _pos(node))
            elif key in (":action", ":predicates", ":types", ":constants", ":functions"):
                self.err(node, f"'{key}' belongs in a domain, not a problem")
            else:
                self.err(node, f"unknown problem section '{key}'")
        if not seen_domain:
            self.err(top, "missing '(:domain NAME)'")
        return Problem(
            name, domain_name, tuple(reqs), tuple(objects), tuple(init), goal, constraints, metric, _pos(top),
            domain_pos,
        )

    def init_fact(self, node: Node) -> Atom | NumericFact | None:
        if not isinstance(node, SList) or not node.items or not isinstance(node.items[0], Sym):
            self.err(node, "expected an initial fact '(pred obj ...)'")
            return None
        head = node.items[0].text
        if head == "=" and len(node.items) == 3 and isinstance(node.items[1], SList):
            fl = self.num_expr(node.items[1])
            val = node.items[2]
            if not (isinstance(val, Sym) and _NUMBER.match(val.text)):
                self.err(val, "expected a number as the initial value")
                return None
            return NumericFact(fl, float(val.text), _pos(node)) if isinstance(fl, FExp) else None
        if head == "at" and len(node.items) == 3 and _numbers(node.items[1:2]):
            self.err(node.items[0], "timed initial literals '(at T fact)' are not supported")
            return None
        if head in ("not", "and", "or", "forall"):
            self.err(node.items[0], f"'{head}' is not allowed in ':init' (list the true facts only)")
            return None
        return self.atom(node)


def _is(node: Node, word: str) -> bool:
    return isinstance(node, Sym) and node.text == word


def _numbers(args: tuple[Node, ...]) -> bool:
    return any(isinstance(a, Sym) and _NUMBER.match(a.text) for a in args)


# ---------------------------------------------------------------- public API
def read_source(source: Source) -> tuple[Domain | Problem | None, list[PDDLError]]:
    """Model of a parsed source and the diagnostics met (model None when unreadable).

    The list holds the errors in reading order, then the lexical warnings (``severity`` tells
    them apart).
    """
    reader = _Reader(source)
    head = reader.header()
    if head is None:
        return None, reader.errors + list(source.warnings)
    kind, name, top = head
    model: Domain | Problem = reader.domain(name, top) if kind == "domain" else reader.problem(name, top)
    return model, reader.errors + list(source.warnings)


def load_text(text: str, *, file: str = "<string>") -> tuple[Domain | Problem | None, list[PDDLError]]:
    """Parse and read PDDL text: (model or None, errors)."""
    try:
        source = parse_text(text, file=file)
    except PDDLSyntaxError as err:
        return None, [err]
    return read_source(source)


def load_file(path: str | Path) -> tuple[Domain | Problem | None, list[PDDLError]]:
    """Read a PDDL file: (model or None, errors); I/O failure raises InputError."""
    from domains.errors import InputError

    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise InputError(f"cannot read {str(p)!r}: {err.strerror or err}") from None
    try:
        text = decode(data, file=str(p))
    except PDDLSyntaxError as err:
        return None, [err]
    return load_text(text, file=str(p))


def raise_errors(errors: list[PDDLError]) -> None:
    """Raise the errors as one PDDLErrors (or the single error) when there are any; warnings are skipped."""
    errors = [e for e in errors if e.severity == "error"]
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise PDDLErrors(errors)
