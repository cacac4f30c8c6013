"""The `pad demo` report's page: one function per section, each from its stage's data.

`pad.report` renders the blocks these return to markdown and HTML.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pad.truth import STATE_TARGET_DEG, STATE_TARGET_MM, executor_tolerances, overlapping_action

if TYPE_CHECKING:
    from pad.demo import Run


@dataclass(frozen=True)
class Block:
    """One piece of the page: kind 'h1' | 'h2' | 'p' | 'table' | 'code' | 'images'."""

    kind: str
    text: str = ""
    rows: tuple[tuple[str, ...], ...] = ()  # table: first row is the header; images: (path, caption)


def _fmt(v: Any) -> str:
    if v is None:
        return "N/A"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1e-2 and v != 0 else f"{v:.2f}"
    if isinstance(v, list | tuple):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return str(v)


def _matches(step: dict[str, Any]) -> str:
    """'yes', or which of action/tool/part/reference differ and what the truth has."""
    if step.get("matches_truth") is None:
        return "N/A"
    if step["matches_truth"]:
        return "yes"
    diff = step.get("differs_from_truth") or {}
    return "**no**: " + ", ".join(f"{k} is {_fmt(v)}" for k, v in diff.items())


def _fmt3(v: Any) -> str:
    return "N/A" if v is None else f"{float(v):.3f}"


def _yes(b: Any) -> str:
    return "N/A" if b is None else ("yes" if b else "**no**")


# ----------------------------------------------------------------------------------- page


def blocks(run: Run) -> list[Block]:
    """The report's content, top to bottom, from whatever stages have run."""
    out = _summary(run)
    for key, section in SECTIONS:
        if key in run.data:
            out.extend(section(run))
    return out + _closing(run)


def _summary(run: Run) -> list[Block]:
    """Title, configuration, where it stopped, the stage table."""
    d = run.data
    out: list[Block] = [Block("h1", "PAD demo: learning the paper's assembly from a simulated demonstration")]
    cfg = run.config
    status = "complete" if run.stopped is None and _all_ran(run) else ("STOPPED" if run.stopped else "in progress")
    out.append(Block("p", f"Scenario `{cfg.scenario}` (paper Table 4), seed {cfg.seed}, "
                          f"{'quick (reduced) run' if cfg.quick else 'full run'}; status: **{status}**."))
    if run.stopped is not None:
        out.append(Block("h2", "Stopped"))
        out.append(Block("p", f"stopped at stage {run.stopped.name}: {run.stopped.error} "
                              f"(exit code {run.stopped.exit_code}). The sections below show what ran before."))
    out.append(Block("h2", "Stages"))
    rows: list[tuple[str, ...]] = [("stage", "status", "wall s", "CPU s", "result")]
    for r in run.records:
        result = r.summary or r.error
        if r.warnings:
            result += "; **warning**: " + "; ".join(r.warnings)
        rows.append((r.title, r.status, f"{r.seconds:.1f}", f"{r.cpu_seconds:.1f}", result))
    rows.append(("total", "", f"{sum(r.seconds for r in run.records):.1f}",
                 f"{sum(r.cpu_seconds for r in run.records):.1f}", ""))
    out.append(Block("table", rows=tuple(rows)))
    load = d.get("host", {})
    if load:
        out.append(Block("p", f"Host: {load.get('cpus')} CPUs, load average {_fmt(load.get('load_start'))} at the start "
                              f"and {_fmt(load.get('load_now'))} at the last stage (a CPU time below the wall time "
                              "means the machine was shared). Target for the full run: under 3 minutes on 2 cores."))
    return out


def _closing(run: Run) -> list[Block]:
    """The GMR figures and the run's notes."""
    out: list[Block] = []
    if "figures" in run.figures or run.figures.get("gmr"):
        out.append(Block("h2", "9. Primitive actions (GMR, like Figs. 22-23)"))
        out.extend(_images(run, "gmr"))
    notes = run.data.get("notes") or []
    if notes:
        out.append(Block("h2", "Notes"))
        for n in notes:
            out.append(Block("p", n))
    return out




def _demonstration(run: Run) -> list[Block]:
    """1. The demonstration folder."""
    d = run.data
    out: list[Block] = []
    dm = d["demonstration"]
    out.append(Block("h2", "1. The demonstration"))
    out.append(Block("p", f"Folder `{dm['folder']}` (the demonstration-folder format `pad learn` reads): "
                          "turntable views per object "
                          f"{', '.join(f'{k} {v}' for k, v in dm['views'].items())}; skeleton stream of "
                          f"{dm['skeleton_samples']} samples at {dm['rate_hz']} Hz; {dm['steps']} assembled-part "
                          f"models ({dm['state_views']} views each). `truth.json` is read only for the "
                          "ground-truth columns of this report."))
    return out


def _recognition(run: Run) -> list[Block]:
    """2. The objects recognised, fit and decision share."""
    d = run.data
    out: list[Block] = []
    rc = d["recognition"]
    out.append(Block("h2", "2. Objects recognised on the turntable"))
    out.append(Block("p", f"Template recogniser (perception.recognition) with a library of all "
                          f"{len(rc['library'])} catalogue objects. Fit: the share of the template's points "
                          "the view explains, mean over the object's views (the overlays show one view's). "
                          "Decision share: the recognised object's share of the summed fits of every "
                          "candidate (1.000 when no other object matched any view); it is the confidence "
                          f"the skill scripts carry. Accuracy {rc['accuracy']:.2f}."))
    rows = [("shown (truth)", "kind", "recognised", "fit", "decision share", "views", "correct")]
    for r in rc["objects"]:
        rows.append((r["shown"], r["kind"], _fmt(r["recognised"]), _fmt3(r.get("fit")), f"{r['confidence']:.3f}",
                     str(r["views"]), _yes(r["correct"])))
    out.append(Block("table", rows=tuple(rows)))
    out.extend(_images(run, "recognition"))
    return out


def _actions(run: Run) -> list[Block]:
    """3. The spotted actions next to the demonstrated and the re-decided ones."""
    d = run.data
    out: list[Block] = []
    ac = d["actions"]
    out.append(Block("h2", "3. Actions spotted in the skeleton stream"))
    out.append(Block("p", f"{ac['evidence']}; sliding window of 15 samples, step 1."))
    truth = (run.objects.get("truth") or {}).get("segments", [])
    steps = (d.get("scripts") or {}).get("steps", [])
    rows = [("#", "samples", "time (s)", "spotted action", "posterior", "demonstrated", "re-decided by the part")]
    for i, s in enumerate(ac["segments"], 1):
        real = overlapping_action(s, truth) if truth else None
        shown = "N/A" if not truth else (real or "nothing") + ("" if real == s["action"] else " (**differs**)")
        again = steps[i - 1] if i <= len(steps) else None
        redecided = "N/A" if again is None else (
            f"{again['action']} ({_fmt3(again.get('confidence', {}).get('action'))})")
        rows.append((str(i), f"{s['start']}-{s['end']}", f"{s['t_start_s']:.1f}-{s['t_end_s']:.1f}",
                     str(s["action"]), f"{s['posterior']:.3f}", shown, redecided))
    out.append(Block("table", rows=tuple(rows)))
    if truth:
        out.append(Block("p", "Demonstrated (truth): " + ", ".join(
            f"{t['action']} ({t['t_start']:.1f}-{t['t_end']:.1f} s)" for t in truth) + "."))
    out.extend(_images(run, "actions"))
    return out


def _scripts(run: Run) -> list[Block]:
    """4. The skill scripts next to the truth."""
    d = run.data
    out: list[Block] = []
    out.append(Block("h2", "4. Skill scripts (Eq. 24) next to the ground truth"))
    out.append(Block("p", "State S = pose of the part in the reference's frame (Eq. 16): translation in mm, "
                          "Euler angles (Eq. 15) in degrees; error modulo the part's symmetry. "
                          f"Target: within {STATE_TARGET_MM:g} mm and {STATE_TARGET_DEG:g} deg. A bare-hand "
                          "action (inserting, aligning: they move alike) is re-decided with the step's part; "
                          "'spotted' is the label and posterior motion gave, 'confidence' the ones the script "
                          "carries. File: `scripts.json`."))
    rows = [("step", "action", "spotted (posterior)", "tool", "part", "reference", "learned S (mm; deg)",
             "truth S (mm; deg)", "error mm", "error deg", "within 3 mm / 3 deg", "matches the truth",
             "confidence")]
    for s in d["scripts"]["steps"]:
        t = s.get("truth") or {}
        conf = ", ".join(f"{k} {_fmt(v)}" for k, v in s.get("confidence", {}).items())
        sp = s.get("spotted")
        spotted = "N/A" if not sp else f"{sp['action']} ({sp['posterior']:.2f})"
        rows.append((str(s["step"]), s["action"], spotted, _fmt(s["tool"]), s["part"], s["reference"],
                     f"{_fmt(s['translation_mm'])}; {_fmt(s['euler_deg'])}",
                     f"{_fmt(t.get('translation_mm'))}; {_fmt(t.get('euler_deg'))}" if t else "N/A",
                     _fmt(s.get("error_mm")), _fmt(s.get("error_deg")), _yes(s.get("within_3mm_3deg")),
                     _matches(s), conf))
    out.append(Block("table", rows=tuple(rows)))
    out.extend(_images(run, "scripts"))
    return out


def _problem(run: Run) -> list[Block]:
    """5. The PDDL 3.0 problem."""
    d = run.data
    out: list[Block] = []
    out.append(Block("h2", "5. PDDL 3.0 problem (Fig. 10)"))
    out.append(Block("p", f"`problem.pddl` for `{d['problem']['domain']}`:"))
    out.append(Block("code", d["problem"]["text"]))
    return out


def _plan(run: Run) -> list[Block]:
    """6. The plan."""
    d = run.data
    out: list[Block] = []
    pl = d["plan"]
    out.append(Block("h2", "6. Plan"))
    out.append(Block("p", f"Planner {pl['planner']}: {pl['status']}, {pl['length']} steps, cost {_fmt(pl['cost'])}, "
                          f"{pl['time_s']:.2f} s (constraints: {pl.get('compilation', '')}). File: `plan.pddl`."))
    if pl["plan"]:
        out.append(Block("code", "\n".join(pl["plan"])))
    return out


def _validation(run: Run) -> list[Block]:
    """7. The plan's validation."""
    d = run.data
    out: list[Block] = []
    v = d["validation"]
    out.append(Block("h2", "7. Validation"))
    fail = v.get("failure")
    out.append(Block("p", f"valid: **{_fmt(bool(v['valid']))}**; metric {_fmt(v.get('metric'))}; violated "
                          f"preferences: {', '.join(v.get('violated') or []) or 'none'}"
                          + (f"; first failure at step {fail['step']}: {fail['reason']}" if fail else "") + "."))
    return out


def _execution(run: Run) -> list[Block]:
    """8. The execution, with the executor's tolerances next to the targets."""
    d = run.data
    out: list[Block] = []
    ex = d["execution"]
    out.append(Block("h2", "8. Execution on the simulated Baxter"))
    timing = (f"simulated {ex['sim_time_s']:.1f} s in {ex['wall_time_s']:.1f} s wall (real-time factor "
              f"{ex['real_time_factor']:.2f})" if "sim_time_s" in ex else "nothing was simulated")
    tol = executor_tolerances(ex)
    out.append(Block("p", f"success: **{_fmt(bool(ex['success']))}**; {timing}. Errors are the simulator's true "
                          "final state against S'i. The robot repeats a step until its own observation (the AR "
                          f"markers) is within {tol['observed_mm']:g} mm / {tol['observed_deg']:g} deg of S'i; "
                          f"the step succeeds when the true state is within {tol['true_mm']:g} mm / "
                          f"{tol['true_deg']:g} deg. The target of an assembly state is {STATE_TARGET_MM:g} mm / "
                          f"{STATE_TARGET_DEG:g} deg (last column). File: `execution.json`."))
    rows = [("#", "plan step", "attempts", "reached postcondition", "error mm", "error deg", "cause", "sim s",
             f"within {STATE_TARGET_MM:g} mm / {STATE_TARGET_DEG:g} deg")]
    for s in ex["steps"]:
        mm, deg = s.get("error_mm"), s.get("error_deg")
        within = None if mm is None or deg is None else bool(mm <= STATE_TARGET_MM and deg <= STATE_TARGET_DEG)
        rows.append((str(s["step"]), s["text"], str(s["attempts"]), _yes(s["success"]), _fmt(mm),
                     _fmt(deg), _fmt(s.get("cause")) + (f": {s['detail']}" if s.get("detail") else ""),
                     f"{s.get('sim_time_s', 0.0):.1f}", _yes(within)))
    out.append(Block("table", rows=tuple(rows)))
    if ex.get("failure"):
        f = ex["failure"]
        where = f"plan step {f.get('step')} ({f.get('action')})" if f.get("step") else str(f.get("when", "start"))
        out.append(Block("p", f"Failure at {where}: {f.get('cause')}: {f.get('detail')}; later steps did not run."))
    if ex.get("replanning"):
        out.append(Block("p", _closed_loop(ex["replanning"])))
    out.extend(_images(run, "execute"))
    return out


def _closed_loop(loop: dict[str, Any]) -> str:
    """The closed loop in one paragraph: the replans and the audit of what was executed."""
    rs = loop.get("replans", [])
    said = "; ".join(f"after step {r['after_step']}: {r['reason']} -> {len(r['plan'])} new steps" for r in rs)
    audit = loop.get("audit", {})
    broken = [c["constraint"] for c in audit.get("constraints", []) if not c.get("holds")]
    verdict = ("the executed sequence satisfies every precondition, hard constraint and the goal of the problem"
               if audit.get("valid") else "the executed sequence does not check: " + "; ".join(
                   [*audit.get("preconditions", []), *broken] or ["the goal does not hold"]))
    return (f"Closed loop: the robot looked after every step and replanned {len(rs)} time(s)"
            f"{': ' + said if said else ''}. Audit over the observed states: {verdict}.")


#: (data key, section) in page order: a section shows once its stage has run.
SECTIONS: list[tuple[str, Callable[[Run], list[Block]]]] = [
    ("demonstration", _demonstration),
    ("recognition", _recognition),
    ("actions", _actions),
    ("scripts", _scripts),
    ("problem", _problem),
    ("plan", _plan),
    ("validation", _validation),
    ("execution", _execution),
]


def _all_ran(run: Run) -> bool:
    from pad.demo import STAGES

    return len(run.records) >= len(STAGES)


def _images(run: Run, stage: str) -> list[Block]:
    paths = run.figures.get(stage, [])
    if not paths:
        return []
    return [Block("images", rows=tuple((p, Path(p).stem.replace("_", " ").replace("-", " ")) for p in paths))]
