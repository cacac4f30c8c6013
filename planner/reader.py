"""S-expressions -> typed PDDL 3.0 model, collecting every structural error with its position."""

from __future__ import annotations

from pathlib import Path

from domains.errors import PDDLError, PDDLErrors, PDDLSyntaxError
from planner.model import (
    Action,
    Atom,
    Derived,
    Domain,
    FExp,
    Formula,
    Function,
    Metric,
    NumericFact,
    Pos,
    Predicate,
    Problem,
    Typed,
)
from planner.read_terms import NUMBER_RE, TermReader, is_word, mentions_number, position
from planner.sexpr import Node, SList, Source, Sym, decode, parse_text


class _Reader(TermReader):
    """One pass over a Source: the definitions (domain, problem) and their sections."""

    # ---------------------------------------------------------------- top level
    def header(self) -> tuple[str, str, SList] | None:
        """('domain'|'problem', name, define-list) of the single top-level definition."""
        nodes = self.source.nodes
        top = nodes[0]
        if not isinstance(top, SList) or not top.items or not is_word(top.items[0], "define"):
            self.err(top, "expected '(define (domain NAME) ...)' or '(define (problem NAME) ...)'")
            return None
        for extra in nodes[1:]:
            self.err(extra, "text after the end of the definition")
        if len(top.items) < 2 or not isinstance(top.items[1], SList) or len(top.items[1].items) != 2:
            self.err(top.items[1] if len(top.items) > 1 else top, "expected '(domain NAME)' or '(problem NAME)'")
            return None
        kind_node, name_node = top.items[1].items
        if not (is_word(kind_node, "domain") or is_word(kind_node, "problem")):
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
            tuple(actions), constraints, position(top), tuple(derived),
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
        return Derived(pname, tuple(params), body, position(head))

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
        return Predicate(pname, tuple(params), position(node)) if pname else None

    def functions(self, body: tuple[Node, ...]) -> list[Function]:
        out: list[Function] = []
        i = 0
        while i < len(body):
            node = body[i]
            ftype = "number"
            if i + 1 < len(body) and is_word(body[i + 1], "-"):  # '(f ?x) - number'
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
                out.append(Function(fname, tuple(params), "number", position(node)))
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
        return Action(aname, tuple(params), pre, eff, position(node)) if aname else None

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
                    domain_pos = position(body[0])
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
                        metric = Metric(body[0].text, expr, position(node))
            elif key in (":action", ":predicates", ":types", ":constants", ":functions"):
                self.err(node, f"'{key}' belongs in a domain, not a problem")
            else:
                self.err(node, f"unknown problem section '{key}'")
        if not seen_domain:
            self.err(top, "missing '(:domain NAME)'")
        return Problem(
            name, domain_name, tuple(reqs), tuple(objects), tuple(init), goal, constraints, metric, position(top),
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
            if not (isinstance(val, Sym) and NUMBER_RE.match(val.text)):
                self.err(val, "expected a number as the initial value")
                return None
            return NumericFact(fl, float(val.text), position(node)) if isinstance(fl, FExp) else None
        if head == "at" and len(node.items) == 3 and mentions_number(node.items[1:2]):
            self.err(node.items[0], "timed initial literals '(at T fact)' are not supported")
            return None
        if head in ("not", "and", "or", "forall"):
            self.err(node.items[0], f"'{head}' is not allowed in ':init' (list the true facts only)")
            return None
        return self.atom(node)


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
