"""An edited PDDL document read incrementally, with the diagnostics of `pad check`.

A document is split at the items of its ``(define ...)`` list (the header, each section):
an edit re-scans only the items it touches, and each item's text is parsed and read once
(planner.sexpr, planner.reader) and cached by its text, so a keystroke in a 20 000-line
domain costs what its section costs. Every item is parsed on its own at a *virtual* line
number of its own, which never changes while the item's text does not; a span table maps
virtual lines to the document's lines, so positions from the parser, the reader and the
checker (planner.check) are translated only when they are reported.

The result equals reading the whole text: the reader reads one section at a time anyway
(sections are independent), so the sections are read inside a synthetic ``(define ...)``
with the real header and the partial models merged field by field; whatever does not fit
this shape (an unbalanced text, several top-level forms, text outside the definition) is
read whole by ``planner.reader.load_text``. tests/editing/test_lsp_document.py checks the
equivalence on the corpus and on random edits.
"""

from __future__ import annotations

import bisect
import dataclasses
from dataclasses import dataclass, field

from domains.errors import PDDLError
from planner.lsp.layout import SYMBOL, Chunk, chunks_at, define_frame, line_col, scan_items, splice
from planner.model import Domain, Problem
from planner.reader import read_source
from planner.sexpr import Comment, Node, SList, Source, Sym, parse_text

__all__ = ["Analysis", "Chunk", "Diagnostic", "Entry", "Reader", "line_col"]


@dataclass(frozen=True)
class Diagnostic:
    """A located message (1-based lines and columns in code points; the end is exclusive)."""

    line: int
    col: int
    end_line: int
    end_col: int
    severity: str  # "error" | "warning"
    message: str
    file: str


@dataclass
class Entry:
    """One parsed item of the define list, at its own virtual lines (shared by equal texts)."""

    text: str
    base: int
    nlines: int
    node: Node | None
    comments: tuple[Comment, ...]
    warnings: tuple[PDDLError, ...]
    error: PDDLError | None
    # per header: the section's diagnostics and the model fields it sets, {field: value}
    read: dict[str, tuple[list[PDDLError], dict[str, object]]] = field(default_factory=dict)
    extents: dict[tuple[int, int], tuple[int, int]] | None = None
    symbols: object = None  # planner.lsp.symbols' occurrences, built on first use


@dataclass
class Analysis:
    """One version of a document: its model, reader diagnostics and position map."""

    file: str
    text: str
    kind: str | None  # "domain" | "problem" | None (unreadable header)
    name: str | None
    model: Domain | Problem | None
    diagnostics: list[PDDLError]  # reader errors and warnings, at virtual positions
    chunks: list[Chunk]
    open_at: int = -1  # offset of the define's '(' (-1: read whole)
    close_at: int = -1  # offset of its ')'
    frame: Entry | None = None  # the virtual place of the define list itself
    whole: Source | None = None  # the parsed text when it was read whole
    _bases: list[int] = field(default_factory=list, repr=False)
    _spans: list[tuple[Entry, Chunk | None, int, int]] = field(default_factory=list, repr=False)

    # ---------------------------------------------------------------- positions
    def index(self) -> None:
        """Build the virtual-line lookup table."""
        rows: list[tuple[Entry, Chunk | None, int, int]] = []
        if self.frame is not None:
            line, col = line_col(self.text, self.open_at)
            rows.append((self.frame, None, line, col))
        rows += [(c.entry, c, c.line, c.col) for c in self.chunks if c.entry is not None]
        rows.sort(key=lambda r: r[0].base)
        self._spans = rows
        self._bases = [r[0].base for r in rows]

    def real(self, line: int, col: int) -> tuple[int, int]:
        """Document position of a virtual position (identity when the text was read whole)."""
        if not self._spans:
            return line, col
        k = bisect.bisect_right(self._bases, line) - 1
        if k < 0:
            return line, col
        entry, _chunk, first, first_col = self._spans[k]
        if line >= entry.base + entry.nlines:
            return line, col
        return first + (line - entry.base), col + (first_col - 1 if line == entry.base else 0)

    def chunk_at_line(self, line: int) -> Chunk | None:
        """The chunk whose text covers document line ``line`` (None outside every chunk)."""
        starts = [c.line for c in self.chunks]
        k = bisect.bisect_right(starts, line) - 1
        while k >= 0:
            c = self.chunks[k]
            if c.entry is not None and c.line + c.entry.nlines - 1 >= line:
                return c
            if c.line < line:
                return None
            k -= 1
        return None

    def virtual(self, chunk: Chunk, line: int, col: int) -> tuple[int, int]:
        """Virtual position inside ``chunk`` of a document position."""
        assert chunk.entry is not None
        vline = chunk.entry.base + (line - chunk.line)
        return vline, col - (chunk.col - 1 if line == chunk.line else 0)

    def extent(self, line: int, col: int) -> tuple[int, int] | None:
        """Virtual end (exclusive) of the node starting at a virtual position, if one does."""
        k = bisect.bisect_right(self._bases, line) - 1
        if k < 0 or not self._spans:
            return None
        entry = self._spans[k][0]
        if entry.node is None:
            return None
        if entry.extents is None:
            entry.extents = {}
            _extents(entry.node, entry.extents)
        return entry.extents.get((line, col))

    def nodes(self) -> tuple[Node, ...]:
        """The items of the define list in document order (virtual positions)."""
        return tuple(c.entry.node for c in self.chunks if c.entry is not None and c.entry.node is not None)

    def located(self, errors: list[PDDLError], file: str | None = None) -> list[Diagnostic]:
        """Diagnostics at document positions for the errors of this document's file."""
        out = []
        for e in errors:
            if file is not None and e.file != file:
                continue
            end = self.extent(e.line, e.column)
            line, col = self.real(e.line, e.column)
            if end is not None:
                end_line, end_col = self.real(*end)
            else:
                end_line, end_col = line, col + max(1, _word_length(self.text, line, col))
            out.append(Diagnostic(line, col, end_line, end_col, getattr(e, "severity", "error"), e.detail, e.file))
        return out


def _extents(node: Node, out: dict[tuple[int, int], tuple[int, int]]) -> None:
    if isinstance(node, Sym):
        out[(node.line, node.col)] = (node.line, node.col + len(node.text))
        return
    out[(node.line, node.col)] = (node.end_line, node.end_col + 1)
    for item in node.items:
        _extents(item, out)


def _word_length(text: str, line: int, col: int) -> int:
    lines = text.split("\n", line)
    if line - 1 >= len(lines):
        return 1
    m = SYMBOL.match(lines[line - 1], col - 1)
    return len(m.group()) if m else 1


# ---------------------------------------------------------------- the reader, one section at a time
class Reader:
    """Reads documents into Analyses, reusing parsed and read sections across versions."""

    def __init__(self) -> None:
        self.cache: dict[str, list[Entry]] = {}
        self.next_base = 1

    def entry(self, text: str, k: int, file: str) -> Entry:
        """The k-th entry for an item text (parsed on first use)."""
        entries = self.cache.setdefault(text, [])
        while len(entries) <= k:
            entries.append(self._parse(text, file))
        return entries[k]

    def _parse(self, text: str, file: str) -> Entry:
        base = self.next_base
        nlines = text.count("\n") + 1
        self.next_base += nlines + 1
        try:
            source = parse_text(text, file=file)
        except PDDLError as err:
            return Entry(text, base, nlines, None, (), (), err)
        shift = base - 1
        node = _shift(source.nodes[0], shift) if len(source.nodes) == 1 else None
        comments = tuple(Comment(c.text, c.line + shift, c.col) for c in source.comments)
        warnings = tuple(_moved(w, w.line + shift, w.column) for w in getattr(source, "warnings", ()))
        return Entry(text, base, nlines, node, comments, warnings, None)

    def frame_entry(self) -> Entry:
        """A fresh virtual place for a define list's own '('."""
        base = self.next_base
        self.next_base += 2
        return Entry("(", base, 1, None, (), (), None)

    def forget_unused(self, used: list[Analysis]) -> None:
        """Drop cached entries no analysis uses any more."""
        keep: dict[str, int] = {}
        for a in used:
            count: dict[str, int] = {}
            for c in a.chunks:
                count[c.text] = count.get(c.text, 0) + 1
            for t, n in count.items():
                keep[t] = max(keep.get(t, 0), n)
        for t in list(self.cache):
            if t not in keep:
                del self.cache[t]
            else:
                del self.cache[t][keep[t]:]

    # ---------------------------------------------------------------- analyse
    def analyse(self, text: str, file: str, previous: Analysis | None = None) -> Analysis:
        """Read ``text`` (reusing ``previous``'s chunks where the text did not change)."""
        layout = self._layout(text, previous)
        if layout is None:
            return self._whole(text, file)
        open_at, close_at, chunks = layout
        counts: dict[str, int] = {}
        cache = self.cache
        for c in chunks:
            k = counts.get(c.text, 0)
            counts[c.text] = k + 1
            entries = cache.get(c.text)
            entry = entries[k] if entries is not None and k < len(entries) else self.entry(c.text, k, file)
            if entry.error is not None or entry.node is None:
                return self._whole(text, file)
            c.entry = entry
        frame = previous.frame if previous is not None and previous.frame is not None else self.frame_entry()
        analysis = Analysis(file, text, None, None, None, [], chunks, open_at, close_at, frame)
        analysis.index()
        self._read(analysis)
        return analysis

    def _whole(self, text: str, file: str) -> Analysis:
        """The text read in one piece, as `pad check` reads it (positions are the document's)."""
        try:
            whole: Source | None = parse_text(text, file=file)
        except PDDLError as err:
            return Analysis(file, text, None, None, None, [err], [])
        assert whole is not None
        model, errors = read_source(whole)
        kind = "domain" if isinstance(model, Domain) else "problem" if isinstance(model, Problem) else None
        return Analysis(file, text, kind, model.name if model else None, model, errors, [], whole=whole)

    def _layout(self, text: str, previous: Analysis | None) -> tuple[int, int, list[Chunk]] | None:
        if previous is not None and previous.chunks:
            spliced = splice(previous.text, previous.open_at, previous.close_at, previous.chunks, text)
            if spliced is not None:
                return spliced
        frame = define_frame(text)
        if frame is None:
            return None
        open_at, close_at = frame
        scanned = scan_items(text, open_at + 1, close_at, 1)
        if scanned is None or scanned[1] != 1:
            return None
        return open_at, close_at, chunks_at(text, scanned[0])

    def _read(self, a: Analysis) -> None:
        """Header, then each section inside a synthetic define; the partial models merged."""
        assert a.frame is not None
        nodes = a.nodes()
        top_pos = (a.frame.base, 1)
        lexical = [w for c in a.chunks if c.entry is not None for w in c.entry.warnings]
        model, head = read_source(Source(a.file, (_top(nodes[:2], top_pos),), ()))
        if model is None:
            a.diagnostics = head + lexical
            return
        kind = "domain" if isinstance(model, Domain) else "problem"
        a.kind, a.name = kind, model.name
        sections = a.chunks[2:]
        dummy: tuple[Node, ...] = ()
        alone: Domain | Problem | None = None  # the header read alone, when no section is (:domain ...)
        if kind == "problem":
            # every problem section is read beside a stand-in (:domain x), so that only the header
            # read says "missing (:domain NAME)", and only when no section is one
            dummy = (SList((Sym(":domain", top_pos[0], 1), Sym("x", top_pos[0], 1)), top_pos[0], 1, top_pos[0], 1),)
            alone = model
            model, with_dummy = read_source(Source(a.file, (_top(nodes[:2] + dummy, top_pos),), ()))
            if any(_section(c) == ":domain" for c in sections):
                head, alone = with_dummy, None
        header_key = ":".join(str(c.entry.base) for c in a.chunks[:2] if c.entry is not None)
        key = f"{kind}:{a.frame.base}:{header_key}"
        assert model is not None
        found: list[PDDLError] = []
        parts: list[dict[str, object]] = []
        for c in sections:
            entry = c.entry
            assert entry is not None and entry.node is not None
            cached = entry.read.get(key)
            if cached is None:
                extra = dummy if _section(c) != ":domain" else ()
                part, errs = read_source(Source(a.file, (_top(nodes[:2] + extra + (entry.node,), top_pos),), ()))
                cached = (errs, _fields_set(model, part))
                entry.read = {key: cached}
            found += cached[0]
            parts.append(cached[1])
        a.model = _merge(model, parts)
        if isinstance(a.model, Problem) and isinstance(alone, Problem):
            a.model = dataclasses.replace(a.model, domain=alone.domain)
        a.diagnostics = found + head + lexical


def _section(c: Chunk) -> str | None:
    node = c.entry.node if c.entry is not None else None
    if isinstance(node, SList) and node.items and isinstance(node.items[0], Sym):
        return node.items[0].text
    return None


def _top(items: tuple[Node, ...], pos: tuple[int, int]) -> SList:
    return SList(items, pos[0], pos[1], pos[0], pos[1])


def _fields_set(empty: Domain | Problem, part: Domain | Problem | None) -> dict[str, object]:
    """What one section adds to the model: its list items and the other fields it sets."""
    if part is None:
        return {}
    out: dict[str, object] = {}
    for f in dataclasses.fields(empty):
        base, value = getattr(empty, f.name), getattr(part, f.name)
        if isinstance(base, tuple):
            if len(value) > len(base):
                out[f.name] = value[len(base):]
        elif value != base:
            out[f.name] = value
    return out


def _merge(empty: Domain | Problem, parts: list[dict[str, object]]) -> Domain | Problem:
    """The model of the whole define list from what each section sets (read with one header).

    Lists concatenate in section order; any other field takes the value of the last section
    that sets it (``:goal``, ``:constraints``, ``:metric``, ``:domain``).
    """
    lists: dict[str, list[object]] = {}
    values: dict[str, object] = {}
    for part in parts:
        for name, value in part.items():
            if isinstance(value, tuple):
                lists.setdefault(name, []).extend(value)
            else:
                values[name] = value
    for name, items in lists.items():
        values[name] = getattr(empty, name) + tuple(items)
    return dataclasses.replace(empty, **values)  # type: ignore[arg-type]


def _shift(node: Node, dl: int) -> Node:
    if isinstance(node, Sym):
        return Sym(node.text, node.line + dl, node.col)
    return SList(tuple(_shift(x, dl) for x in node.items), node.line + dl, node.col, node.end_line + dl, node.end_col)


def _moved(e: PDDLError, line: int, col: int) -> PDDLError:
    out = type(e).__new__(type(e))
    out.__dict__.update(e.__dict__)
    out.line, out.column = line, col
    out.args = e.args
    return out
