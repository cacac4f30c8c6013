"""`pad lsp`: the Language Server Protocol over stdio, with pygls; every answer comes from
planner.lsp.workspace (positions converted between the protocol's units and code points here).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, TypeVar

from lsprotocol import types as lsp
from pygls.lsp.server import LanguageServer
from pygls.uris import from_fs_path, to_fs_path
from pygls.workspace import TextDocument

from planner.lsp.document import Diagnostic
from planner.lsp.workspace import Location, Workspace

_KINDS = {"action": lsp.SymbolKind.Method, "predicate": lsp.SymbolKind.Boolean, "function": lsp.SymbolKind.Function,
          "type": lsp.SymbolKind.Class, "object": lsp.SymbolKind.Constant}
_ITEM_KINDS = {"predicate": lsp.CompletionItemKind.Function, "function": lsp.CompletionItemKind.Function,
               "type": lsp.CompletionItemKind.Class, "object": lsp.CompletionItemKind.Constant,
               "variable": lsp.CompletionItemKind.Variable, "requirement": lsp.CompletionItemKind.Keyword,
               "action": lsp.CompletionItemKind.Method}
log = logging.getLogger(__name__)
H = TypeVar("H", bound=Callable[..., Any])


class PddlServer(LanguageServer):
    """The pygls server holding one Workspace."""

    def __init__(self) -> None:
        # the installed distribution's version: planner may not import pad (docs/architecture.md)
        from importlib.metadata import PackageNotFoundError, version

        try:
            pad_version = version("pad-assembly")
        except PackageNotFoundError:  # run from a source tree that was never installed
            pad_version = "0"
        super().__init__("pad-lsp", pad_version, text_document_sync_kind=lsp.TextDocumentSyncKind.Incremental)
        self.pddl = Workspace()

    def path(self, uri: str) -> str:
        """The file path of a document URI (the URI itself when it is not a file)."""
        return to_fs_path(uri) or uri

    def uri(self, path: str) -> str:
        """The URI of a path."""
        return from_fs_path(path) or path

    def document(self, uri: str) -> TextDocument:
        """pygls' copy of the text (kept in sync by pygls for full and incremental changes)."""
        return self.workspace.get_text_document(uri)

    # ---------------------------------------------------------------- positions
    def position(self, uri: str, pos: lsp.Position) -> tuple[int, int]:
        """1-based line and code-point column of a protocol position."""
        doc = self.document(uri)
        p = doc.position_codec.position_from_client_units(doc.lines, pos)
        return p.line + 1, p.character + 1

    def range(self, path: str, line: int, col: int, end_line: int, end_col: int) -> lsp.Range:
        """The protocol range of a 1-based code-point range."""
        uri = self.uri(path)
        lines = self.document(uri).lines if uri in self.workspace.text_documents else None
        start = lsp.Position(line - 1, col - 1)
        end = lsp.Position(end_line - 1, end_col - 1)
        if lines is not None:
            codec = self.document(uri).position_codec
            start, end = codec.position_to_client_units(lines, start), codec.position_to_client_units(lines, end)
        return lsp.Range(start, end)

    def location(self, loc: Location) -> lsp.Location:
        """A protocol location."""
        return lsp.Location(self.uri(loc.file), self.range(loc.file, loc.line, loc.col, loc.end_line, loc.end_col))

    def publish(self, path: str) -> None:
        """Send the document's diagnostics."""
        found = self.pddl.diagnostics(path)
        self.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(
            uri=self.uri(path), diagnostics=[self._diagnostic(path, d) for d in found]))

    def _diagnostic(self, path: str, d: Diagnostic) -> lsp.Diagnostic:
        severity = lsp.DiagnosticSeverity.Warning if d.severity == "warning" else lsp.DiagnosticSeverity.Error
        return lsp.Diagnostic(self.range(path, d.line, d.col, d.end_line, d.end_col), d.message, severity=severity,
                              source="pad")

    def refresh(self, uri: str) -> None:
        """Re-read a document and publish its diagnostics and those of the problems that depend on it."""
        path = self.path(uri)
        analysis = self.pddl.update(path, self.document(uri).source)
        self.publish(path)
        if analysis.kind == "domain":
            for problem in self.pddl.problems_of(analysis):
                self.publish(problem.file)


def _safe(default: Any) -> Callable[[H], H]:
    """Answer ``default`` (and log) instead of failing: half-typed text must never stop the server."""
    def wrap(fn: H) -> H:
        def inner(ls: PddlServer, params: Any) -> Any:
            try:
                return fn(ls, params)
            except Exception:
                log.exception("pad lsp: %s failed", fn.__name__)
                return default
        inner.__name__ = fn.__name__
        return inner  # type: ignore[return-value]
    return wrap


class _RequestFailed(Exception):
    """A request the server refuses (pygls answers it with an error response)."""


# ---------------------------------------------------------------- the features, one handler each
@_safe(None)
def did_open(ls: PddlServer, params: lsp.DidOpenTextDocumentParams) -> None:
    ls.refresh(params.text_document.uri)


@_safe(None)
def did_change(ls: PddlServer, params: lsp.DidChangeTextDocumentParams) -> None:
    ls.refresh(params.text_document.uri)


@_safe(None)
def did_close(ls: PddlServer, params: lsp.DidCloseTextDocumentParams) -> None:
    ls.pddl.close(ls.path(params.text_document.uri))
    ls.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(uri=params.text_document.uri,
                                                                      diagnostics=[]))


@_safe(None)
def hover(ls: PddlServer, params: lsp.HoverParams) -> lsp.Hover | None:
    uri = params.text_document.uri
    text = ls.pddl.hover(ls.path(uri), *ls.position(uri, params.position))
    if text is None:
        return None
    return lsp.Hover(lsp.MarkupContent(lsp.MarkupKind.Markdown, text))


@_safe([])
def definition(ls: PddlServer, params: lsp.DefinitionParams) -> list[lsp.Location]:
    uri = params.text_document.uri
    return [ls.location(x) for x in ls.pddl.definition(ls.path(uri), *ls.position(uri, params.position))]


@_safe([])
def references(ls: PddlServer, params: lsp.ReferenceParams) -> list[lsp.Location]:
    uri = params.text_document.uri
    found = ls.pddl.references(ls.path(uri), *ls.position(uri, params.position),
                               include_declaration=params.context.include_declaration)
    return [ls.location(x) for x in found]


@_safe(lsp.CompletionList(is_incomplete=False, items=[]))
def completion(ls: PddlServer, params: lsp.CompletionParams) -> lsp.CompletionList:
    uri = params.text_document.uri
    items = [lsp.CompletionItem(label, kind=_ITEM_KINDS.get(kind), detail=kind)
             for label, kind in ls.pddl.completion(ls.path(uri), *ls.position(uri, params.position))]
    return lsp.CompletionList(is_incomplete=False, items=items)


def rename(ls: PddlServer, params: lsp.RenameParams) -> lsp.WorkspaceEdit | None:
    uri = params.text_document.uri
    try:
        found = ls.pddl.rename(ls.path(uri), *ls.position(uri, params.position), params.new_name)
    except ValueError as err:
        raise _RequestFailed(str(err)) from None
    changes = {ls.uri(path): [lsp.TextEdit(ls.range(path, x.line, x.col, x.end_line, x.end_col),
                                           params.new_name.lower()) for x in locs]
               for path, locs in found.items()}
    return lsp.WorkspaceEdit(changes=changes)


@_safe(None)
def formatting(ls: PddlServer, params: lsp.DocumentFormattingParams) -> list[lsp.TextEdit] | None:
    uri = params.text_document.uri
    doc = ls.document(uri)
    text = ls.pddl.format(ls.path(uri))
    if text is None or text == doc.source:
        return [] if text is not None else None
    end = lsp.Position(len(doc.lines), 0)
    return [lsp.TextEdit(lsp.Range(lsp.Position(0, 0), end), text)]


@_safe([])
def symbols(ls: PddlServer, params: lsp.DocumentSymbolParams) -> list[lsp.DocumentSymbol]:
    path = ls.path(params.text_document.uri)
    out = []
    for s in ls.pddl.symbols(path):
        r = ls.range(path, s.range.line, s.range.col, s.range.end_line, s.range.end_col)
        out.append(lsp.DocumentSymbol(s.name, _KINDS.get(s.kind, lsp.SymbolKind.Variable), r, r, detail=s.kind))
    return out


#: (protocol method, its options, handler) of every feature the server offers
_FEATURES: tuple[tuple[str, Any, Callable[..., Any]], ...] = (
    (lsp.TEXT_DOCUMENT_DID_OPEN, None, did_open),
    (lsp.TEXT_DOCUMENT_DID_CHANGE, None, did_change),
    (lsp.TEXT_DOCUMENT_DID_CLOSE, None, did_close),
    (lsp.TEXT_DOCUMENT_HOVER, None, hover),
    (lsp.TEXT_DOCUMENT_DEFINITION, None, definition),
    (lsp.TEXT_DOCUMENT_REFERENCES, None, references),
    (lsp.TEXT_DOCUMENT_COMPLETION, lsp.CompletionOptions(trigger_characters=["(", "-", " ", ":"]), completion),
    (lsp.TEXT_DOCUMENT_RENAME, None, rename),
    (lsp.TEXT_DOCUMENT_FORMATTING, None, formatting),
    (lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL, None, symbols),
)


def build() -> PddlServer:
    """The server with every feature registered."""
    server = PddlServer()
    for method, options, handler in _FEATURES:
        server.feature(method, options)(handler)
    return server


def serve() -> None:
    """Run the server on stdin/stdout until the client says exit."""
    import os

    if os.environ.get("PAD_LSP_LOG"):  # a log file for debugging an editor session
        logging.basicConfig(filename=os.environ["PAD_LSP_LOG"], level=logging.INFO)
    build().start_io()
