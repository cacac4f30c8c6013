"""Diagnostics latency of `pad lsp` after a change, on the largest domain of the corpus.

A pygls client starts `python -m pad lsp`, opens the domain, then sends edits one at a time
(incremental changes: a space, a newline, a typo and its fix, inside actions spread over the
file) and measures each change from the didChange notification to the publishDiagnostics
that answers it. The baseline, measured in the same run, is reading and checking the whole
text as `pad check` does (planner.reader.load_text + planner.check.check).

    python benchmarks/lsp.py [DOMAIN] [--edits N]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import sys
import time
from pathlib import Path

from lsprotocol import types as lsp
from pygls.lsp.client import LanguageClient
from pygls.uris import from_fs_path

REPO = Path(__file__).resolve().parents[1]


def largest_domain() -> Path:
    ref = os.environ.get("PAD_REFERENCE")
    root = Path(ref) / "pddl" if ref else None
    domains = [p for p in root.glob("**/*.pddl") if "domain" in p.name] if root is not None else []
    if not domains:
        sys.exit(f"no corpus under {root} (set PAD_REFERENCE); pass a domain file")
    return max(domains, key=lambda p: p.stat().st_size)


def edits(text: str, n: int) -> list[tuple[int, str, int]]:
    """(offset, inserted text, removed length): pairs typing then removing a space, a newline or
    a stray symbol (an error, then its fix) before an action's ``:effect``, actions spread over
    the file; each pair leaves the text as it was."""
    starts = [i for i in range(len(text)) if text.startswith("(:action", i)]
    out: list[tuple[int, str, int]] = []
    for k in range(n):
        pair = k // 2
        if starts:
            begin = starts[(pair * 7919) % len(starts)]
            at = text.find(":effect", begin)
            at = at if at > 0 else begin + 1
        else:
            at = len(text) // 2
        typed = (" ", "\n", " x")[pair % 3]
        out.append((at, typed, 0) if k % 2 == 0 else (at, "", len(typed)))
    return out


def position(text: str, offset: int) -> lsp.Position:
    line = text.count("\n", 0, offset)
    return lsp.Position(line, offset - (text.rfind("\n", 0, offset) + 1))


async def run(domain: Path, n: int) -> tuple[list[float], float]:
    text = domain.read_text(encoding="utf-8")
    client = LanguageClient("bench", "1")
    got: asyncio.Event = asyncio.Event()
    uri = from_fs_path(str(domain)) or ""

    @client.feature(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
    def _diagnostics(params: lsp.PublishDiagnosticsParams) -> None:
        got.set()

    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    await client.start_io(sys.executable, "-m", "pad", "lsp", env=env)
    await client.initialize_async(lsp.InitializeParams(capabilities=lsp.ClientCapabilities()))
    client.initialized(lsp.InitializedParams())
    t0 = time.perf_counter()
    client.text_document_did_open(lsp.DidOpenTextDocumentParams(lsp.TextDocumentItem(uri, "pddl", 1, text)))
    await asyncio.wait_for(got.wait(), 600)
    opened = time.perf_counter() - t0
    times: list[float] = []
    for version, (at, insert, remove) in enumerate(edits(text, n), start=2):
        got.clear()
        start, end = position(text, at), position(text, at + remove)
        change = lsp.TextDocumentContentChangePartial(range=lsp.Range(start, end), text=insert)
        t0 = time.perf_counter()
        client.text_document_did_change(lsp.DidChangeTextDocumentParams(
            lsp.VersionedTextDocumentIdentifier(version=version, uri=uri), [change]))
        await asyncio.wait_for(got.wait(), 600)
        times.append(time.perf_counter() - t0)
        text = text[:at] + insert + text[at + remove:]
    await client.shutdown_async(None)
    client.exit(None)
    await client.stop()
    return times, opened


def whole_read(domain: Path, repeats: int = 3) -> float:
    from planner.check import check
    from planner.model import Domain
    from planner.reader import load_text

    text = domain.read_text(encoding="utf-8")
    best = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        model, errors = load_text(text, file=str(domain))
        if isinstance(model, Domain) and not errors:
            check(model, domain_file=str(domain))
        best.append(time.perf_counter() - t0)
    return statistics.median(best)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("domain", nargs="?", type=Path)
    parser.add_argument("--edits", type=int, default=40)
    args = parser.parse_args()
    domain = args.domain or largest_domain()
    sys.path.insert(0, str(REPO))
    text = domain.read_text(encoding="utf-8")
    load = os.getloadavg()
    times, opened = asyncio.run(run(domain, args.edits))
    baseline = whole_read(domain)
    ms = sorted(t * 1000 for t in times)
    print(f"domain: {domain} ({text.count(chr(10)) + 1} lines, {len(text)} bytes)")
    print(f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; at end: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'measure':<44} {'ms':>10}")
    print(f"{'open (first diagnostics)':<44} {opened * 1000:>10.0f}")
    print(f"{'change -> diagnostics, median':<44} {statistics.median(ms):>10.1f}")
    print(f"{'change -> diagnostics, 90th percentile':<44} {ms[int(0.9 * (len(ms) - 1))]:>10.1f}")
    print(f"{'change -> diagnostics, max':<44} {ms[-1]:>10.1f}")
    print(f"{'baseline: whole read + check (pad check)':<44} {baseline * 1000:>10.1f}")
    print(f"changes: {len(ms)}; target: median < 100 ms")


if __name__ == "__main__":
    main()
