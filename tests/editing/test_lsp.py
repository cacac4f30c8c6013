"""`pad lsp` driven by pygls' own client over a pipe: a whole editing session per domain.

initialize, didOpen of a domain with an undeclared predicate (the diagnostic lands on its
line), didChange fixing it (the diagnostic clears), hover, definition, references,
completion, rename, formatting, document symbols, a problem with its domain, shutdown, exit.
"""

from __future__ import annotations

import asyncio
import os
import re
import sys
from pathlib import Path
from typing import Any

import pytest
from lsprotocol import types as lsp
from pygls.lsp.client import LanguageClient
from pygls.uris import from_fs_path

REPO = Path(__file__).resolve().parents[2]
ASSEMBLY = REPO / "domains" / "assembly"


class _Timed:
    """The client's requests, each answered within a minute (a hung server fails the test)."""

    def __init__(self, client: LanguageClient) -> None:
        self.client = client

    def __getattr__(self, name: str) -> Any:
        method = getattr(self.client, name)

        async def call(*args: Any) -> Any:
            return await asyncio.wait_for(method(*args), 60)

        return call


class Session:
    """A pygls client running `python -m pad lsp` in a subprocess."""

    def __init__(self) -> None:
        self.client = LanguageClient("pad-test", "1")
        self.timed = _Timed(self.client)
        self.diagnostics: dict[str, list[lsp.Diagnostic]] = {}
        self.published: dict[str, asyncio.Event] = {}

        @self.client.feature(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
        def _diagnostics(params: lsp.PublishDiagnosticsParams) -> None:
            self.diagnostics[params.uri] = params.diagnostics
            self.published.setdefault(params.uri, asyncio.Event()).set()

    async def start(self, root: Path) -> lsp.InitializeResult:
        env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        await self.client.start_io(sys.executable, "-m", "pad", "lsp", env=env)
        return await self.client.initialize_async(lsp.InitializeParams(
            capabilities=lsp.ClientCapabilities(), root_uri=from_fs_path(str(root)),
            workspace_folders=[lsp.WorkspaceFolder(from_fs_path(str(root)) or "", "root")]))

    def _event(self, uri: str) -> asyncio.Event:
        return self.published.setdefault(uri, asyncio.Event())

    async def open(self, path: Path, text: str) -> list[lsp.Diagnostic]:
        uri = from_fs_path(str(path)) or ""
        self._event(uri).clear()
        self.client.text_document_did_open(lsp.DidOpenTextDocumentParams(
            lsp.TextDocumentItem(uri, "pddl", 1, text)))
        return await self.wait(uri)

    async def change(self, path: Path, version: int, changes: list[lsp.TextDocumentContentChangeEvent]
                     ) -> list[lsp.Diagnostic]:
        uri = from_fs_path(str(path)) or ""
        self._event(uri).clear()
        self.client.text_document_did_change(lsp.DidChangeTextDocumentParams(
            lsp.VersionedTextDocumentIdentifier(version=version, uri=uri), changes))
        return await self.wait(uri)

    async def wait(self, uri: str) -> list[lsp.Diagnostic]:
        await asyncio.wait_for(self._event(uri).wait(), 60)
        return self.diagnostics[uri]

    async def stop(self) -> None:
        await self.client.shutdown_async(None)
        self.client.exit(None)
        await asyncio.wait_for(self.client.stop(), 30)


def _pos(text: str, needle: str, nth: int = 0, offset: int = 0) -> lsp.Position:
    """Protocol position of the nth occurrence of ``needle`` (plus ``offset`` characters)."""
    at = -1
    for _ in range(nth + 1):
        at = text.index(needle, at + 1)
    at += offset
    line = text.count("\n", 0, at)
    return lsp.Position(line, at - (text.rfind("\n", 0, at) + 1))


def _doc(path: Path) -> lsp.TextDocumentIdentifier:
    return lsp.TextDocumentIdentifier(from_fs_path(str(path)) or "")


def _apply(text: str, edits: list[lsp.TextEdit]) -> str:
    lines = text.split("\n")
    offsets = [0]
    for ln in lines:
        offsets.append(offsets[-1] + len(ln) + 1)

    def off(p: lsp.Position) -> int:
        return offsets[p.line] + p.character

    for e in sorted(edits, key=lambda e: off(e.range.start), reverse=True):
        text = text[: off(e.range.start)] + e.new_text + text[off(e.range.end):]
    return text


def _first_atom(text: str) -> tuple[str, int]:
    """The predicate of the first atom of the first action's precondition and its offset."""
    from planner.model import Atom, Domain
    from planner.reader import load_text

    model, _ = load_text(text)
    assert isinstance(model, Domain)

    def atoms(f: object) -> list[Atom]:
        if isinstance(f, Atom):
            return [f] if f.pred != "=" else []
        out: list[Atom] = []
        for name in ("args", "arg", "body", "left", "right"):
            sub = getattr(f, name, None)
            for g in sub if isinstance(sub, tuple) else (sub,) if sub is not None else ():
                out += atoms(g)
        return out

    first = next(a for act in model.actions for a in atoms(act.precondition) if a.pos is not None)
    assert first.pos is not None
    lines = text.split("\n")
    at = sum(len(x) + 1 for x in lines[: first.pos.line - 1]) + first.pos.col  # just after '('
    while text[at].isspace():
        at += 1
    return first.pred, at


def _symbol_offsets(text: str, name: str) -> list[int]:
    """Offsets where ``name`` stands as a whole symbol (case-insensitive, comments skipped)."""
    code = re.sub(r";[^\n]*", lambda m: " " * len(m.group()), text.lower())
    return [m.start() for m in re.finditer(r"(?<=[\s(])" + re.escape(name) + r"(?=[\s)])", code)]


def _at(text: str, offset: int) -> lsp.Position:
    line = text.count("\n", 0, offset)
    return lsp.Position(line, offset - (text.rfind("\n", 0, offset) + 1))


async def _session(domain: Path, problem: Path | None, tmp: Path) -> dict[str, object]:
    """Run the whole session on a copy of ``domain`` (and ``problem``); returns what it saw."""
    original = domain.read_text(encoding="utf-8")
    work = tmp / domain.name
    work.write_text(original, encoding="utf-8")
    pred, use = _first_atom(original)
    broken = original[:use] + "undeclared-thing" + original[use + len(pred):]
    s = Session()
    seen: dict[str, object] = {}
    init = await s.start(tmp)
    assert init.capabilities.hover_provider and init.capabilities.rename_provider
    diags = await s.open(work, broken)
    seen["broken"] = diags
    line = broken.count("\n", 0, use)
    assert any(d.range.start.line == line and "undeclared predicate 'undeclared-thing'" in d.message for d in diags), diags
    # incremental change putting the right name back: the diagnostic clears
    start = _pos(broken, "undeclared-thing")
    end = lsp.Position(start.line, start.character + len("undeclared-thing"))
    diags = await s.change(work, 2, [lsp.TextDocumentContentChangePartial(lsp.Range(start, end), pred)])
    assert not [d for d in diags if d.severity == lsp.DiagnosticSeverity.Error], diags
    text = original
    # a full-text change (what some clients send) gives the same
    diags = await s.change(work, 3, [lsp.TextDocumentContentChangeWholeDocument(text)])
    assert not [d for d in diags if d.severity == lsp.DiagnosticSeverity.Error]
    # half-typed text never stops the server
    half = text[: len(text) // 2]
    await s.change(work, 4, [lsp.TextDocumentContentChangeWholeDocument(half)])
    diags = await s.change(work, 5, [lsp.TextDocumentContentChangeWholeDocument(text)])
    assert not [d for d in diags if d.severity == lsp.DiagnosticSeverity.Error]

    use_pos = _at(text, use + 1)
    hover = await s.timed.text_document_hover_async(lsp.HoverParams(_doc(work), use_pos))
    assert hover is not None and isinstance(hover.contents, lsp.MarkupContent)
    assert pred.lower() in hover.contents.value and "declared at" in hover.contents.value
    seen["hover"] = hover.contents.value
    defs = await s.timed.text_document_definition_async(lsp.DefinitionParams(_doc(work), use_pos))
    assert isinstance(defs, list) and len(defs) == 1
    decl_line = defs[0].range.start.line
    assert text.split("\n")[decl_line].lower().count(pred.lower()) >= 1
    refs = await s.timed.text_document_references_async(lsp.ReferenceParams(
        context=lsp.ReferenceContext(include_declaration=True), text_document=_doc(work), position=use_pos))
    assert refs is not None
    expected = len(_symbol_offsets(text, pred))
    assert len([r for r in refs if r.uri == _doc(work).uri]) == expected
    seen["references"] = len(refs)
    # completion of a predicate at the start of a new precondition atom
    comp_at = _pos(text.lower(), ":precondition", offset=len(":precondition"))
    typed = text.split("\n")
    typed[comp_at.line] = typed[comp_at.line][: comp_at.character] + " (" + typed[comp_at.line][comp_at.character:]
    await s.change(work, 6, [lsp.TextDocumentContentChangeWholeDocument("\n".join(typed))])
    items = await s.timed.text_document_completion_async(lsp.CompletionParams(
        _doc(work), lsp.Position(comp_at.line, comp_at.character + 2)))
    labels = {i.label for i in (items.items if isinstance(items, lsp.CompletionList) else items or [])}
    assert pred.lower() in labels
    await s.change(work, 7, [lsp.TextDocumentContentChangeWholeDocument(text)])
    if ":requirements" in text.lower():
        req_pos = _pos(text.lower(), ":requirements", offset=len(":requirements") + 1)
        items = await s.timed.text_document_completion_async(lsp.CompletionParams(_doc(work), req_pos))
        labels = {i.label for i in (items.items if isinstance(items, lsp.CompletionList) else items or [])}
        assert ":typing" in labels and ":strips" in labels
    # rename the predicate everywhere in the domain
    edit = await s.timed.text_document_rename_async(lsp.RenameParams(_doc(work), use_pos, "renamed-pred"))
    assert edit is not None and edit.changes
    renamed = _apply(text, edit.changes[_doc(work).uri])
    assert "renamed-pred" in renamed and not _symbol_offsets(renamed, pred)
    diags = await s.change(work, 8, [lsp.TextDocumentContentChangeWholeDocument(renamed)])
    assert not [d for d in diags if d.severity == lsp.DiagnosticSeverity.Error], diags
    await s.change(work, 9, [lsp.TextDocumentContentChangeWholeDocument(text)])
    # formatting is pad fmt
    from planner.fmt import format_text

    edits = await s.timed.text_document_formatting_async(lsp.DocumentFormattingParams(
        _doc(work), lsp.FormattingOptions(tab_size=2, insert_spaces=True)))
    assert _apply(text, edits or []) == format_text(text)
    symbols = await s.timed.text_document_document_symbol_async(lsp.DocumentSymbolParams(_doc(work)))
    names = {x.name for x in symbols or []}
    assert pred.lower() in names
    seen["symbols"] = len(names)
    if problem is not None:
        ptext = problem.read_text(encoding="utf-8")
        pwork = tmp / problem.name
        pwork.write_text(ptext, encoding="utf-8")
        diags = await s.open(pwork, ptext)
        assert not [d for d in diags if d.severity == lsp.DiagnosticSeverity.Error], diags
        obj = re.search(r":objects\s+([^\s()]+)", ptext, re.IGNORECASE)
        assert obj is not None
        name = obj.group(1).lower()
        uses = _symbol_offsets(ptext, name)
        refs = await s.timed.text_document_references_async(lsp.ReferenceParams(
            context=lsp.ReferenceContext(True), text_document=lsp.TextDocumentIdentifier(from_fs_path(str(pwork)) or ""),
            position=_at(ptext, uses[-1])))
        assert refs is not None and len(refs) == len(uses), (refs, uses)
        bad = ptext.lower().replace(f"({pred.lower()} ", "(undeclared-thing ", 1)
        if bad != ptext.lower():
            diags = await s.change(pwork, 2, [lsp.TextDocumentContentChangeWholeDocument(bad)])
            assert any("undeclared-thing" in d.message for d in diags)
    await s.stop()
    return seen


def run_session(domain: Path, problem: Path | None, tmp: Path) -> dict[str, object]:
    return asyncio.run(_session(domain, problem, tmp))


def test_session_on_the_assembly_domain(tmp_path: Path) -> None:
    seen = run_session(ASSEMBLY / "domain.pddl", ASSEMBLY / "problems" / "paper.pddl", tmp_path)
    assert "precondition:" in str(seen["hover"]) or "predicate" in str(seen["hover"])


IPC = ["ipc/gripper", "ipc/elevators-sat08-strips",
       pytest.param("classical/blocks", marks=pytest.mark.slow), pytest.param("ipc/trucks", marks=pytest.mark.slow),
       pytest.param("ipc/pipesworld-tankage", marks=pytest.mark.slow)]


@pytest.mark.parametrize("variant", IPC)
def test_session_on_ipc_domains(reference_dir: Path, tmp_path: Path, variant: str) -> None:
    folder = reference_dir / "pddl" / variant
    domains = sorted(folder.glob("domain*.pddl"))
    if not domains:
        pytest.skip(f"{variant} not in the reference data")
    problems = sorted(p for p in folder.glob("*.pddl") if "domain" not in p.name)
    run_session(domains[0], problems[0] if problems else None, tmp_path)
