"""What the `pad demo` report checks against the simulated demonstration's truth.

The truth (`truth.json`, written by the simulated rig) is never used to learn: only to say, per
stage, where the result differs from what was demonstrated. A stage whose result differs gets
a warning (its status in the stage table is "warning", not "ok").
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pad.demo import Run

#: The target of a learned or executed assembly state: within this of the demonstrated one.
STATE_TARGET_MM = 3.0
STATE_TARGET_DEG = 3.0


def executor_tolerances(report: dict[str, Any] | None = None) -> dict[str, float]:
    """When the executor counts a plan step as reached (mm, deg): on the truth and on its observation.

    The ones an execution report states (what that run used), else the executor's defaults.
    """
    from executor.tolerances import TOLERANCES

    stated = (report or {}).get("tolerances") or {}
    return {k: float(stated.get(k, v)) for k, v in TOLERANCES.to_json().items()}


def compare_steps(script: Any, truth: dict[str, Any] | None) -> list[dict[str, Any]]:
    """Per learned step: action/tool/part/reference/state next to the demonstration's truth (mm, deg)."""
    import numpy as np

    from domains.catalogue import load_catalogue
    from domains.state import AssemblyState

    cat = load_catalogue()
    t_steps = (truth or {}).get("steps", [])
    rows = []
    for i, s in enumerate(script.steps):
        row: dict[str, Any] = {
            "step": i + 1, "action": s.action, "tool": s.tool, "part": s.part, "reference": s.reference,
            "result": s.result,
            "translation_mm": [round(v, 2) for v in s.state.translation_mm],
            "euler_deg": [round(v, 2) for v in s.state.euler_deg],
            "confidence": dict(getattr(s, "confidence", None) or {}),
        }
        if i < len(t_steps):
            t = t_steps[i]
            T = AssemblyState.from_matrix(np.asarray(t["state"], dtype=float))
            sym = cat.get(s.part).symmetry if s.part in cat else None
            e_mm, e_deg = s.state.error_to(T, sym)
            differs = {k: t[k] for k in ("action", "tool", "part", "reference") if row[k] != t[k]}
            row["differs_from_truth"] = differs
            row["truth"] = {"action": t["action"], "tool": t["tool"], "part": t["part"], "reference": t["reference"],
                            "translation_mm": [round(v, 2) for v in T.translation_mm],
                            "euler_deg": [round(v, 2) for v in T.euler_deg]}
            row["matches_truth"] = not differs
            row["error_mm"] = round(float(e_mm), 3)
            row["error_deg"] = round(float(e_deg), 3)
            row["within_3mm_3deg"] = bool(e_mm <= STATE_TARGET_MM and e_deg <= STATE_TARGET_DEG)
        rows.append(row)
    return rows


def overlapping_action(segment: dict[str, Any], others: list[dict[str, Any]]) -> str | None:
    """The action of the one of ``others`` (samples start-end) overlapping ``segment`` most, or None."""
    best, over = None, 0
    for t in others:
        o = min(t["end"], segment["end"]) - max(t["start"], segment["start"])
        if o > over:
            best, over = t["action"], o
    return best


def warnings(run: Run, stage: str) -> list[str]:
    """Where the stage's result differs from the truth (or from its target), one line each."""
    d = run.data
    truth = run.objects.get("truth") or {}
    out: list[str] = []
    if stage == "recognition" and "recognition" in d:
        out += [f"{r['shown']} recognised as {r['recognised']}" for r in d["recognition"]["objects"]
                if not r["correct"]]
    elif stage == "actions" and "actions" in d and truth.get("segments"):
        segs, shown = d["actions"]["segments"], truth["segments"]
        if len(segs) != len(shown):
            out.append(f"{len(segs)} actions spotted, {len(shown)} demonstrated")
        for i, s in enumerate(segs, 1):
            real = overlapping_action(s, shown)
            if real != s["action"]:
                out.append(f"action {i} spotted as {s['action']} (posterior {s['posterior']:.2f}), "
                           f"demonstrated {real or 'nothing'}")
    elif stage == "scripts" and "scripts" in d:
        for s in d["scripts"]["steps"]:
            if s.get("matches_truth") is False:
                diff = ", ".join(f"{k} {s[k]} (demonstrated {v})" for k, v in s["differs_from_truth"].items())
                out.append(f"step {s['step']}: {diff}")
            if s.get("within_3mm_3deg") is False:
                out.append(f"step {s['step']}: state {s['error_mm']:.2f} mm / {s['error_deg']:.2f} deg off "
                           f"(target {STATE_TARGET_MM:g} mm / {STATE_TARGET_DEG:g} deg)")
    elif stage == "execute" and "execution" in d:
        tol = executor_tolerances(d["execution"])
        for s in d["execution"].get("steps", []):
            mm, deg = s.get("error_mm"), s.get("error_deg")
            if s.get("success") and mm is not None and deg is not None and (
                    mm > STATE_TARGET_MM or deg > STATE_TARGET_DEG):
                out.append(f"plan step {s['step']} reached at {mm:.2f} mm / {deg:.2f} deg: outside "
                           f"{STATE_TARGET_MM:g} mm / {STATE_TARGET_DEG:g} deg (the executor accepts "
                           f"{tol['true_mm']:g} mm / {tol['true_deg']:g} deg)")
    return out
