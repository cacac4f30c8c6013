"""The documents an editor has open, their diagnostics and the name lookups of the language server.

Pure Python over planner.lsp.document (incremental reading), planner.lsp.checking (the
checker) and planner.lsp.symbols (occurrences); paths are strings and positions 1-based
(line, column in code points). A problem's domain is the open document, else the file in
the problem's folder, whose ``(define (domain NAME)`` matches the problem's ``(:domain NAME)``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from planner.check import REQUIREMENTS
from planner.lsp.checking import DomainChecker, check_problem
from planner.lsp.document import Analysis, Diagnostic, Reader
from planner.lsp.symbols import RENAMABLE, Occurrence, occurrences, resolve_variable
from planner.model import Domain, Problem
from planner.sexpr import SList, Sym

_DOMAIN_HEADER = re.compile(r"\(\s*define\s*\(\s*domain\s+([^\s()]+)", re.IGNORECASE)
_NAME = re.compile(r"^[a-z][a-z0-9_\-]*$")


@dataclass(frozen=True)
class Location:
    """A range in a file (1-based, end exclusive)."""

    file: str
    line: int
    col: int
    end_line: int
    end_col: int


@dataclass(frozen=True)
class Symbol:
    """A declaration for the document outline."""

    name: str
    kind: str
    range: Location
    selection: Location


class Workspace:
    """Open documents (by path), files read from disk for domain lookup, their analyses."""

    def __init__(self) -> None:
        self.reader = Reader()
        self.docs: dict[str, Analysis] = {}
        self.disk: dict[str, tuple[float, Analysis]] = {}
        self.checkers: dict[str, DomainChecker] = {}
        self.good: dict[str, Analysis] = {}  # the last version of each document that parsed
        self.updates = 0

    # ---------------------------------------------------------------- documents
    def update(self, path: str, text: str) -> Analysis:
        """Read a new version of an open document."""
        analysis = self.reader.analyse(text, path, self.docs.get(path))
        self.docs[path] = analysis
        self.updates += 1
        if self.updates % 200 == 0:  # sections typed over and gone: drop their cached parses
            self.reader.forget_unused([*self.docs.values(), *self.good.values(), *(a for _, a in self.disk.values())])
        if analysis.chunks or analysis.whole is not None:
            self.good[path] = analysis
        return analysis

    def close(self, path: str) -> None:
        """Forget an open document."""
        self.docs.pop(path, None)
        self.checkers.pop(path, None)
        self.good.pop(path, None)
        self.reader.forget_unused([*self.docs.values(), *self.good.values(), *(a for _, a in self.disk.values())])

    def analysis(self, path: str) -> Analysis | None:
        """The open document, else the file on disk (read once per modification time)."""
        if path in self.docs:
            return self.docs[path]
        p = Path(path)
        try:
            mtime = p.stat().st_mtime
            if path in self.disk and self.disk[path][0] == mtime:
                return self.disk[path][1]
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            return None
        analysis = self.reader.analyse(text, path)
        self.disk[path] = (mtime, analysis)
        return analysis

    def domain_of(self, problem: Analysis) -> Analysis | None:
        """The domain a problem names, among the open documents, else in the problem's folder."""
        if not isinstance(problem.model, Problem):
            return None
        name = problem.model.domain
        for a in (*self.docs.values(), *self.good.values()):
            if a.kind == "domain" and a.name == name:
                return a
        folder = Path(problem.file).parent
        for f in sorted(folder.glob("*.pddl")):
            if str(f) == problem.file:
                continue
            try:
                with f.open(encoding="utf-8", errors="replace") as fh:
                    head = fh.read(4096)
            except OSError:
                continue
            m = _DOMAIN_HEADER.search(re.sub(r";[^\n]*", "", head))
            if m and m.group(1).lower() == name:
                found = self.analysis(str(f))
                if found is not None and found.kind == "domain":
                    return found
        return None

    def problems_of(self, domain: Analysis) -> list[Analysis]:
        """Open problems whose domain is ``domain``."""
        return [a for a in self.docs.values() if a.kind == "problem" and self.domain_of(a) is domain]

    # ---------------------------------------------------------------- diagnostics
    def diagnostics(self, path: str) -> list[Diagnostic]:
        """The reader's and the checker's findings for an open document (as `pad check` finds them)."""
        a = self.docs[path]
        out = a.located(a.diagnostics)
        if any(getattr(e, "severity", "error") == "error" for e in a.diagnostics):
            return out
        if isinstance(a.model, Domain):
            checker = self.checkers.setdefault(path, DomainChecker())
            out += a.located(checker.check(a.model, path), path)
        elif isinstance(a.model, Problem):
            d = self.domain_of(a)
            where = self._domain_name_range(a)
            if d is None:
                out.append(Diagnostic(*where, "warning", f"domain '{a.model.domain}' is not open and not in "
                                      f"this folder: the problem is checked without it", path))
            elif any(getattr(e, "severity", "error") == "error" for e in d.diagnostics) or not isinstance(
                    d.model, Domain):
                out.append(Diagnostic(*where, "warning", f"domain '{a.model.domain}' ({d.file}) has errors: "
                                      "the problem is checked once they are fixed", path))
            else:
                out += a.located(check_problem(d.model, a.model, d.file, path), path)
        return sorted(out, key=lambda x: (x.line, x.col))

    def _domain_name_range(self, a: Analysis) -> tuple[int, int, int, int]:
        for occ in self._occurrences(a):
            if occ.kind == "domain" and not occ.decl:
                line, col = a.real(occ.line, occ.col)
                return line, col, line, col + len(occ.name)
        return 1, 1, 1, 2

    # ---------------------------------------------------------------- occurrences
    def _occurrences(self, a: Analysis) -> list[Occurrence]:
        if a.chunks:
            out: list[Occurrence] = []
            for c in a.chunks:
                if c.entry is None or c.entry.node is None:
                    continue
                if c.entry.symbols is None:
                    c.entry.symbols = occurrences(c.entry.node)
                out += c.entry.symbols  # type: ignore[arg-type]
            return out
        if a.whole is not None and a.whole.nodes and isinstance(a.whole.nodes[0], SList):
            return [o for item in a.whole.nodes[0].items for o in occurrences(item)]
        return []

    def _at(self, path: str, line: int, col: int) -> tuple[Analysis, Occurrence] | None:
        a = self.docs.get(path) or self.analysis(path)
        if a is None:
            return None
        if a.chunks:
            chunk = a.chunk_at_line(line)
            if chunk is None or chunk.entry is None or chunk.entry.node is None:
                return None
            vline, vcol = a.virtual(chunk, line, col)
            if chunk.entry.symbols is None:
                chunk.entry.symbols = occurrences(chunk.entry.node)
            found = [o for o in chunk.entry.symbols if o.covers(vline, vcol)]  # type: ignore[attr-defined]
        else:
            found = [o for o in self._occurrences(a) if o.covers(line, col)]
        return (a, found[0]) if found else None

    def _family(self, a: Analysis) -> list[Analysis]:
        """The domain and the problems that go with a document (domain first)."""
        domain = a if a.kind == "domain" else self.domain_of(a)
        out = [domain] if domain is not None else []
        if domain is not None:
            out += [p for p in self.problems_of(domain) if p is not a]
        if a.kind == "problem":
            out.append(a)
        return out

    def _loc(self, a: Analysis, occ: Occurrence) -> Location:
        line, col = a.real(occ.line, occ.col)
        return Location(a.file, line, col, line, col + len(occ.name))

    def _matches(self, a: Analysis, occ: Occurrence) -> list[tuple[Analysis, Occurrence]]:
        """Every occurrence of the same name and kind (variables: in the same scope)."""
        if occ.kind == "variable":
            local = self._occurrences(a)
            decl = occ if occ.decl else resolve_variable(occ, local)
            if decl is None:
                return [(a, occ)]
            return [(a, o) for o in local if o.kind == "variable" and o.name == occ.name and
                    (o is decl or (not o.decl and resolve_variable(o, local) == decl))]
        family = self._family(a) if occ.kind in RENAMABLE | {"preference", "requirement"} else [a]
        return [(f, o) for f in family for o in self._occurrences(f) if o.kind == occ.kind and o.name == occ.name]

    # ---------------------------------------------------------------- queries
    def definition(self, path: str, line: int, col: int) -> list[Location]:
        """Where the name at the position is declared."""
        hit = self._at(path, line, col)
        if hit is None:
            return []
        a, occ = hit
        return [self._loc(f, o) for f, o in self._matches(a, occ) if o.decl]

    def references(self, path: str, line: int, col: int, include_declaration: bool = True) -> list[Location]:
        """Every use of the name at the position across the domain and its open problems."""
        hit = self._at(path, line, col)
        if hit is None:
            return []
        a, occ = hit
        return [self._loc(f, o) for f, o in self._matches(a, occ) if include_declaration or not o.decl]

    def rename(self, path: str, line: int, col: int, new_name: str) -> dict[str, list[Location]]:
        """Ranges to replace by ``new_name`` in each file; raises ValueError when it cannot be renamed."""
        hit = self._at(path, line, col)
        if hit is None:
            raise ValueError("no name to rename here")
        a, occ = hit
        if occ.kind not in RENAMABLE:
            raise ValueError(f"a {occ.kind} cannot be renamed")
        new = new_name.lower()
        if not _NAME.match(new):
            raise ValueError(f"invalid PDDL name {new_name!r}")
        out: dict[str, list[Location]] = {}
        for f, o in self._matches(a, occ):
            out.setdefault(f.file, []).append(self._loc(f, o))
        return out

    def hover(self, path: str, line: int, col: int) -> str | None:
        """The declaration of the name at the position, as Markdown."""
        hit = self._at(path, line, col)
        if hit is None:
            return None
        a, occ = hit
        decls = [(f, o) for f, o in self._matches(a, occ) if o.decl]
        if occ.kind == "requirement":
            implied = REQUIREMENTS.get(occ.name)
            if implied is None:
                return f"`{occ.name}`: not a requirement PAD knows"
            return f"requirement `{occ.name}`" + (f", implies {', '.join(implied)}" if implied else "")
        if not decls:
            return f"{occ.kind} `{occ.name}`: not declared"
        f, d = decls[0]
        where = f"{Path(f.file).name}:{f.real(d.line, d.col)[0]}"
        if occ.kind == "action":
            return _action_hover(f, occ.name, where)
        if d.detail.startswith("("):
            body = d.detail + (" - number" if occ.kind == "function" else "")
        else:
            body = f"{d.name} - {d.detail}" if d.detail else d.name
        what = "constant" if occ.kind == "object" and f.kind == "domain" else occ.kind
        return f"{what} `{body}`  \ndeclared at {where}"

    def completion(self, path: str, line: int, col: int) -> list[tuple[str, str]]:
        """Names that may stand at the position: (label, kind)."""
        a = self.docs.get(path)
        if a is None:
            return []
        context = _context(a.text, line, col)
        names: dict[str, str] = {}
        a = self.good.get(path, a)  # half-typed text: the names of the last version that parsed
        family = self._family(a)
        if context == "requirement":
            return [(r, "requirement") for r in sorted(REQUIREMENTS)]
        wanted = {"type": {"type"}, "head": {"predicate", "function"}, "term": {"object"},
                  "section": set()}.get(context, set())
        for f in family:
            for o in self._occurrences(f):
                if o.decl and o.kind in wanted:
                    names.setdefault(o.name, o.kind)
        if context == "type":
            names.setdefault("object", "type")
        if context == "term":
            hit_scope = _scope_at(self, a, line)
            for o in self._occurrences(a):
                if o.kind == "variable" and o.decl and o.scope and hit_scope is not None and o.scope[-1] == hit_scope:
                    names.setdefault(o.name, "variable")
        return sorted(names.items())

    def format(self, path: str) -> str | None:
        """The document as `pad fmt` writes it; None when it does not read as PDDL."""
        from planner.fmt import format_text

        a = self.docs[path]
        if any(getattr(e, "severity", "error") == "error" for e in a.diagnostics):
            return None
        return format_text(a.text, file=path)

    def symbols(self, path: str) -> list[Symbol]:
        """Actions, predicates, functions, types, constants and objects declared in a document."""
        a = self.docs[path]
        out = []
        for o in self._occurrences(a):
            if o.decl and o.kind in ("action", "predicate", "function", "type", "object"):
                loc = self._loc(a, o)
                out.append(Symbol(o.name, o.kind, loc, loc))
        return out


def _action_hover(a: Analysis, name: str, where: str) -> str:
    from planner.why import text
    from planner.writer import effect_node

    assert isinstance(a.model, Domain)
    act = a.model.action(name)
    if act is None:
        return f"action `{name}`  \ndeclared at {where}"
    params = " ".join(f"{p.name} - {' '.join(p.types)}" for p in act.params)
    lines = [f"action `({name} {params})`" if params else f"action `({name})`", f"declared at {where}"]
    if act.precondition is not None:
        lines.append(f"precondition: `{_short(text(act.precondition))}`")
    if act.effect is not None:
        from planner.fmt import format_tree

        eff = " ".join(x.strip() for x in format_tree((effect_node(act.effect),)).splitlines())
        lines.append(f"effect: `{_short(eff)}`")
    return "  \n".join(lines)


def _short(s: str, n: int = 240) -> str:
    return s if len(s) <= n else s[: n - 3] + "..."


def _scope_at(ws: Workspace, a: Analysis, line: int) -> tuple[int, int] | None:
    """The virtual position of the action whose text covers the line (its variables' scope)."""
    if not a.chunks:
        return None
    chunk = a.chunk_at_line(line)
    node = chunk.entry.node if chunk is not None and chunk.entry is not None else None
    if isinstance(node, SList) and node.items and isinstance(node.items[0], Sym) and node.items[0].text == ":action":
        return (node.line, node.col)
    return None


_TOKEN = re.compile(r";[^\n]*|[()]|[^\s();]+")


def _context(text: str, line: int, col: int) -> str:
    """What may stand at the position: 'requirement', 'type', 'head', 'term' or 'section' (half-typed text too)."""
    lines = text.split("\n")
    before = "\n".join(lines[: line - 1] + [lines[line - 1][: col - 1] if line - 1 < len(lines) else ""])
    stack: list[list[str]] = [[]]
    for m in _TOKEN.finditer(before):
        tok = m.group()
        if tok.startswith(";"):
            continue
        if tok == "(":
            stack.append([])
        elif tok == ")":
            if len(stack) > 1:
                stack.pop()
        else:
            stack[-1].append(tok.lower())
    partial = not before[-1:].isspace() and before[-1:] not in ("(", ")", "")
    current = stack[-1][:-1] if partial and stack[-1] else stack[-1]
    heads = [s[0] for s in stack if s]
    if ":requirements" in heads:
        return "requirement"
    if current and current[-1] == "-":
        return "type"
    if not current:
        return "section" if len(stack) <= 2 else "head"
    return "term"
