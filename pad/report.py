"""The `pad demo` report folder: `index.md`, `index.html` (self-contained, stdlib html) and PNG figures.

The page is built once as a list of blocks (`pad.report_page`: heading, text, table, code, images) and rendered to
both markdown and HTML, so the two always say the same. It is rewritten after every stage: a
run that stops shows what was done and a "stopped at stage X: reason" section.
"""

from __future__ import annotations

import html
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from domains.files import write_atomic
from pad.report_page import Block, blocks
from pad.truth import overlapping_action

if TYPE_CHECKING:
    from pad.demo import Run


def to_markdown(page: list[Block]) -> str:
    """Render blocks as GitHub-flavoured markdown."""
    out: list[str] = []
    for b in page:
        if b.kind == "h1":
            out.append(f"# {b.text}\n")
        elif b.kind == "h2":
            out.append(f"## {b.text}\n")
        elif b.kind == "p":
            out.append(b.text + "\n")
        elif b.kind == "code":
            out.append("```\n" + b.text.rstrip("\n") + "\n```\n")
        elif b.kind == "table":
            head, *body = b.rows
            cell = [[c.replace("|", "\\|").replace("\n", " ") for c in r] for r in b.rows]
            out.append("| " + " | ".join(cell[0]) + " |")
            out.append("|" + "---|" * len(head))
            out.extend("| " + " | ".join(r) + " |" for r in cell[1:])
            out.append("")
        elif b.kind == "images":
            out.extend(f"![{cap}]({p})" for p, cap in b.rows)
            out.append("")
    return "\n".join(out).rstrip("\n") + "\n"


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.45}
h1{font-size:1.6em;border-bottom:2px solid #c33;padding-bottom:.3em}h2{margin-top:1.8em;font-size:1.25em}
table{border-collapse:collapse;margin:.8em 0;font-size:.9em}th,td{border:1px solid #ccc;padding:.3em .55em;
text-align:left;vertical-align:top}th{background:#f3f3f3}tr:nth-child(even) td{background:#fafafa}
pre{background:#f6f8fa;padding:.8em;overflow-x:auto;font-size:.85em;border:1px solid #e3e3e3}
code{background:#f6f8fa;padding:0 .2em}figure{display:inline-block;margin:.5em;vertical-align:top}
figure img{max-width:520px;border:1px solid #ddd}figcaption{font-size:.8em;color:#555;text-align:center}
.stopped{background:#fff3f3;border-left:4px solid #c33;padding:.5em 1em}
"""


def _inline(text: str) -> str:
    """Escape, then the two markdown marks the page uses: **bold** and `code`."""
    import re

    s = html.escape(text)
    s = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", s)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", s)


def to_html(page: list[Block], title: str = "PAD demo report") -> str:
    """Render blocks as one self-contained static HTML page (inline CSS, relative image links)."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    stopped_next = False
    for b in page:
        if b.kind == "h1":
            out.append(f"<h1>{_inline(b.text)}</h1>")
        elif b.kind == "h2":
            out.append(f"<h2>{_inline(b.text)}</h2>")
            stopped_next = b.text == "Stopped"
        elif b.kind == "p":
            cls = ' class="stopped"' if stopped_next else ""
            out.append(f"<p{cls}>{_inline(b.text)}</p>")
            stopped_next = False
        elif b.kind == "code":
            out.append(f"<pre>{html.escape(b.text)}</pre>")
        elif b.kind == "table":
            head, *body = b.rows
            out.append("<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr></thead><tbody>")
            out.extend("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body)
            out.append("</tbody></table>")
        elif b.kind == "images":
            out.extend(f'<figure><a href="{html.escape(p, quote=True)}"><img src="{html.escape(p, quote=True)}" '
                       f'alt="{html.escape(cap, quote=True)}"></a><figcaption>{html.escape(cap)}</figcaption></figure>'
                       for p, cap in b.rows)
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_report(run: Run) -> tuple[Path, Path]:
    """Write index.md, index.html and demo.json (stage timings, data) atomically; returns the two pages."""
    from pad.demo import summary_json

    page = blocks(run)
    md = write_atomic(run.out / "index.md", to_markdown(page))
    page_html = write_atomic(run.out / "index.html", to_html(page))
    doc = {**summary_json(run), "data": run.data, "figures": run.figures}
    write_atomic(run.out / "demo.json", json.dumps(doc, indent=1, default=_plain) + "\n")
    return md, page_html


def _plain(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


# ----------------------------------------------------------------------------------- figures


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return write_atomic(path, buf.getvalue())


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def heatmap(path: Path, labels_true: list[str], labels_pred: list[str], counts: np.ndarray, title: str) -> Path:
    """A confusion matrix (rows truth, columns decision), row-normalised, counts annotated."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(1.2 + 0.55 * len(labels_pred), 1.0 + 0.45 * len(labels_true)))
    rows = counts.sum(axis=1, keepdims=True)
    share = np.divide(counts, rows, out=np.zeros_like(counts, dtype=float), where=rows > 0)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(labels_pred)), labels_pred, rotation=45, ha="right")
    ax.set_yticks(range(len(labels_true)), labels_true)
    for i in range(counts.shape[0]):
        for j in range(counts.shape[1]):
            if counts[i, j]:
                ax.text(j, i, f"{int(counts[i, j])}", ha="center", va="center",
                        color="white" if share[i, j] > 0.5 else "black", fontsize=8)
    ax.set_xlabel("recognised")
    ax.set_ylabel("shown / demonstrated")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def overlay(path: Path, items: list[tuple[str, Any, Any, np.ndarray, str, float]]) -> Path:
    """Recognition overlays: each scene view (grey) with the matched template moved onto it (red)."""
    from perception.registration import points_colours

    plt = _pyplot()
    n = len(items)
    cols = min(4, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (shown, scene, template, T, name, score) in zip(axes.ravel(), items, strict=False):
        s, _ = points_colours(scene)
        t, _ = points_colours(template)
        t = t @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]
        ax.scatter(s[:, 0], -s[:, 1], s=1, c="0.6")
        ax.scatter(t[:, 0], -t[:, 1], s=1, c="tab:red", alpha=0.5)
        ax.set_aspect("equal")
        ax.set_title(f"{shown} -> {name} (fit {score:.2f})", fontsize=9)
    fig.suptitle("Recognition: scene view (grey), matched template (red), camera image plane")
    fig.tight_layout()
    return _save(fig, path)


def registration_overlay(path: Path, items: list[tuple[str, np.ndarray, np.ndarray]]) -> Path:
    """Like Fig. 19: each assembled-part model (grey) with the part model registered onto it (red); x-z view."""
    plt = _pyplot()
    n = len(items)
    cols = min(3, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (label, assembled, part) in zip(axes.ravel(), items, strict=False):
        ax.scatter(assembled[:, 0], assembled[:, 2], s=1, c="0.6")
        ax.scatter(part[:, 0], part[:, 2], s=1, c="tab:red", alpha=0.6)
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
    fig.suptitle("Registration: assembled model (grey), part model at the estimated pose (red)")
    fig.tight_layout()
    return _save(fig, path)


def write_figures(run: Run) -> int:
    """Write every figure the run's data allows into `figures/`; returns how many were written."""
    folder = run.out / "figures"
    n = 0
    d = run.data
    overlays = run.objects.get("recognition_overlays") or []
    if overlays:
        run.figure("recognition", overlay(folder / "recognition-overlays.png", overlays))
        n += 1
    if "recognition" in d:
        rows = d["recognition"]["objects"]
        shown = [r["shown"] for r in rows]
        pred = sorted({*shown, *(str(r["recognised"]) for r in rows)})
        m = np.zeros((len(shown), len(pred)))
        for i, r in enumerate(rows):
            m[i, pred.index(str(r["recognised"]))] += 1
        run.figure("recognition", heatmap(folder / "confusion-objects.png", shown, pred, m, "Objects on the turntable"))
        n += 1
    truth = (run.objects.get("truth") or {}).get("segments", [])
    if "actions" in d and truth:
        labels_t = sorted({t["action"] for t in truth})
        segs = d["actions"]["segments"]
        pred = sorted({*labels_t, *(s["action"] for s in segs)}) + ["missed"]
        m = np.zeros((len(labels_t), len(pred)))
        for t in truth:  # each demonstrated action against the spotted segment overlapping it most
            best = overlapping_action(t, segs) or "missed"
            m[labels_t.index(t["action"]), pred.index(best)] += 1
        run.figure("actions", heatmap(folder / "confusion-actions.png", labels_t, pred, m, "Demonstrated actions"))
        n += 1
    regs = run.objects.get("registrations") or []
    if regs:
        run.figure("scripts", registration_overlay(folder / "registration-overlays.png", regs))
        n += 1
    prims = run.objects.get("primitives") or {}
    if prims:
        from learning.plots import plot_primitive

        drawn = run.objects.get("gmr_figures") or {}  # drawn beside the execution (pad.demo.stage_execute)
        for action, prim in sorted(prims.items()):
            paths = drawn[action] if action in drawn else plot_primitive(prim, folder, stem=f"gmr-{action}")
            for p in paths:
                run.figure("gmr", p)
                n += 1
        _pyplot().close("all")
    return n
