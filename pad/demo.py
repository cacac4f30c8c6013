"""`pad demo`: the paper's scenario end to end, one function per stage (orchestration only).

demonstration (simulated rig) -> object recognition -> action recognition -> skill scripts
(states estimated per step, Eq. 24) -> PDDL 3.0 problem -> plan -> validation -> execution on the
simulated Baxter -> report. Every algorithm lives in its package; this module only calls them in
order, keeps what each stage produced, and hands it to `pad.report` after every stage so a run
that stops half way still leaves a readable (partial) report.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from domains.errors import ExecutionError, PadError
from domains.files import write_atomic
from pad import truth
from pad.aside import KeyFrames, aside_worker, draw_gmr, drawn
from pad.demo_run import (
    ARTEFACTS,
    REPORT_FORMAT,
    DemoConfig,
    Run,
    Stage,
    StageRecord,
    check_out,
    exit_code,
    load_average,
    one_line,
    prepare_out,
    run_stages,
    summary_json,
)

__all__ = ["ARTEFACTS", "REPORT_FORMAT", "STAGES", "DemoConfig", "ExecutionFailed", "Run", "StageRecord",
           "check_out", "exit_code", "prepare_out", "run_demo", "summary_json"]

DOMAIN_FILE = Path(__file__).resolve().parents[1] / "domains" / "assembly" / "domain.pddl"


# ----------------------------------------------------------------------------------- stages


def stage_demonstration(run: Run) -> str:
    """Simulate the human demonstration on the rig and write its folder (the format `pad learn` reads)."""
    from perception.demofolder import read_meta, read_truth
    from perception.sim.demonstration import DemoOptions, write_demonstration

    quick = run.config.quick
    opts = DemoOptions(part_views=4 if quick else 8, state_views=6 if quick else 8)
    folder = run.out / "demonstration"
    res = write_demonstration(folder, scenario=run.config.scenario, seed=run.config.seed, options=opts,
                              pool=run.objects.get("pool"))
    meta = read_meta(folder)
    run.objects["demo_dir"] = folder
    run.objects["truth"] = read_truth(folder).to_json()  # only for the report's ground-truth column, never for learning
    run.data["demonstration"] = {
        "folder": "demonstration/",
        "objects": list(res.objects),
        "views": {k: len(v) for k, v in meta.views.items()},
        "steps": res.steps,
        "skeleton_samples": res.samples,
        "rate_hz": meta.rate_hz,
        "state_views": opts.state_views,
    }
    return f"{len(res.objects)} objects scanned, {res.samples} skeleton samples, {res.steps} assembled-part models"


def stage_recognition(run: Run) -> str:
    """Recognise every object shown on the turntable (learning.induce.recognise_objects, rig templates)."""
    from domains.catalogue import load_catalogue
    from learning import induce as ind
    from learning.evidence import rig_templates

    cat = load_catalogue()
    demo = ind.read_demo_folder(run.objects["demo_dir"])
    # the rig's template library holds every catalogue object, so look-alikes compete
    templates = _templates(run.objects.pop("templates", None)) or rig_templates(cat.ids(), cache_dir=_template_cache())
    views = [v for obj in demo.objects for v in obj.views]
    found = _find_all(templates, views, run.config.seed, run.objects.get("pool"))
    by_view = {id(v): d for v, d in zip(views, found, strict=True)}  # the folder's own view arrays

    objects = ind.recognise_objects(demo, lambda view: by_view[id(view)], cat)
    run.objects.update(demo=demo, catalogue=cat, recognised=objects)
    overlays = []
    for obj, rec in zip(demo.objects, objects, strict=True):
        hit = next(((v, d) for v in obj.views for d in by_view[id(v)][:1] if d.name == rec.name), None)
        if hit is not None:
            views_of = templates[rec.name]
            tpl = views_of[min(int(getattr(hit[1], "template", 0)), len(views_of) - 1)]  # the view that matched
            overlays.append((obj.folder, hit[0], tpl, hit[1].transform, rec.name, hit[1].score))
    run.objects["recognition_overlays"] = overlays
    # fit: the recogniser's score (share of template points explained), mean over the views;
    # confidence: the decision's share of every candidate's summed fits (what the scripts carry)
    rows: list[dict[str, Any]] = [{"shown": o.folder, "kind": o.kind, "recognised": o.name,
                                   "fit": round(float(o.scores.get(o.name, 0.0)) / max(len(d.views), 1), 3),
                                   "confidence": round(float(o.confidence), 3),
                                   "views": len(d.views), "correct": o.name == o.folder,
                                   "runner_up": next((str(n) for n in o.scores if n != o.name), None)}
                                  for o, d in zip(objects, demo.objects, strict=True)]
    run.data["recognition"] = {"library": list(cat.ids()), "objects": rows,
                               "accuracy": round(float(np.mean([r["correct"] for r in rows])), 3)}
    ok = sum(r["correct"] for r in rows)
    return f"{ok}/{len(rows)} objects recognised correctly"


def _find_chunk(templates: dict[str, list[np.ndarray]], views: list[Any], seed: int) -> list[Any]:
    """Worker: one recogniser of `templates`, its detections in each of `views`."""
    from perception.recognition import Recognizer

    finder = Recognizer(dict[str, object | list[object]](templates), seed=seed)
    return [finder.find(v) for v in views]


def _templates(pending: dict[str, Any] | None) -> dict[str, list[np.ndarray]] | None:
    """The rig templates rendered beside the demonstration (object id -> future), None if any failed."""
    if not pending:
        return None
    try:
        return {oid: fut.result()[oid] for oid, fut in pending.items()}
    except Exception:  # noqa: BLE001 - any worker failure: the stage renders them in this process
        return None


def _find_all(templates: dict[str, list[np.ndarray]], views: list[Any], seed: int, pool: Any = None) -> list[Any]:
    """Detections in every view, on both cores (each call is deterministic: same as in turn)."""
    from pad.runner import worker_pool

    chunks = [views[0::2], views[1::2]]
    try:
        if pool is not None:  # the run's workers
            parts = list(pool.map(_find_chunk, [templates] * 2, chunks, [seed] * 2))
        else:
            with worker_pool(2) as own:
                parts = list(own.map(_find_chunk, [templates] * 2, chunks, [seed] * 2))
    except OSError:  # no processes here: in this one
        return _find_chunk(templates, views, seed)
    out: list[Any] = [None] * len(views)
    out[0::2], out[1::2] = parts
    return out


def stage_actions(run: Run) -> str:
    """Spot the actions in the skeleton stream: HMMs (cached) fused with the object evidence (Eq. 8-13)."""
    from platformdirs import user_cache_dir

    from learning import action_models as am
    from learning import induce as ind

    demo = run.objects["demo"]
    pending = run.objects.pop("hmm_training", None)
    if pending is not None:  # trained beside the demonstration stage; a failure there retrains here
        try:
            pending.result()
        except Exception:  # noqa: BLE001 - any worker failure: fall back to training in this process
            pass
    hmm = am.trained_hmm(seed=0, cache_dir=Path(user_cache_dir("pad")) / "models")
    recognizer = am.action_recognizer(hmm, seed=run.config.seed)
    part_probs, tool_probs = am.object_evidence(run.objects["recognised"])
    spotted = ind.spot_actions(demo.stream, recognizer, len(demo.states), part_probs, tool_probs)
    run.objects["spotted"] = spotted
    run.objects["action_recognizer"] = recognizer
    t = demo.stream.t
    run.data["actions"] = {
        "samples": int(len(t)),
        "segments": [{"start": int(s.start), "end": int(s.end), "t_start_s": round(float(t[s.start]), 2),
                      "t_end_s": round(float(t[min(s.end, len(t)) - 1]), 2),
                      "action": s.action, "posterior": round(float(s.confidence), 3)} for s in spotted],
        "evidence": ("HMMs (paper configuration, simulated subject 0) fused with the recognised parts and "
                     "tools; bare-hand labels (inserting/aligning) are re-decided by each step's part in "
                     "the skill scripts below"),
    }
    return f"{len(spotted)} actions: {', '.join(s.action for s in spotted)}"


def stage_scripts(run: Run) -> str:
    """Assembly states per step and the skill scripts (Eq. 24): learning.induce; written as scripts.json."""
    from domains.skills import write_skill_script
    from learning import action_models as am
    from learning import induce as ind
    from perception.state import estimate_state

    demo = run.objects["demo"]
    regs: list[tuple[str, np.ndarray, np.ndarray]] = []

    def estimate(part: Any, reference: Any, assembled: Any, **kw: Any) -> tuple[Any, float]:
        # perception.state.estimate_state, keeping its registration for the Fig. 19-like overlay
        est = estimate_state(part, reference, assembled, **kw)
        T = np.asarray(est.part_registration.transform)
        p = np.asarray(part)[:, :3] @ T[:3, :3].T + T[:3, 3]
        regs.append((f"step {len(regs) + 1}: fitness {est.fitness:.2f}, rms {est.rms_m * 1e3:.1f} mm",
                     np.asarray(assembled)[:, :3], p))
        return np.asarray(est.matrix, dtype=float), float(est.fitness)

    # Motion alone cannot tell inserting from aligning: re-decide bare-hand steps by their part,
    # as `pad learn` does.
    relabel = am.part_relabeler(run.objects["action_recognizer"].priors)
    script = ind.induce(demo, run.objects["recognised"], run.objects["spotted"], run.objects["catalogue"],
                        estimate=estimate, relabel=relabel, seed=run.config.seed, pool=run.objects.get("pool"))
    write_skill_script(run.out / "scripts.json", script)
    run.objects["script"] = script
    run.objects["registrations"] = regs
    rows = truth.compare_steps(script, run.objects.get("truth"))
    for row, act in zip(rows, run.objects["spotted"], strict=False):  # the label motion gave, before the part
        row["spotted"] = {"action": act.action, "posterior": round(float(act.confidence), 3)}
    run.data["scripts"] = {"steps": rows}
    within = [s["within_3mm_3deg"] for s in rows if s.get("within_3mm_3deg") is not None]
    same = [s["matches_truth"] for s in rows if s.get("matches_truth") is not None]
    return (f"{len(script.steps)} skill steps; {sum(same)}/{len(same)} match the demonstrated steps; "
            f"{sum(within)}/{len(within)} states within 3 mm / 3 deg")


def stage_problem(run: Run) -> str:
    """The PDDL 3.0 problem (Fig. 10) from the skill scripts; written as problem.pddl and loaded."""
    from domains.problem import build_problem
    from executor.grounding import SKILL_ACTIONS
    from planner.load import load_task

    text = build_problem(run.objects["script"], name="demo", primitives=SKILL_ACTIONS, reach=_reach(run))
    write_atomic(run.out / "problem.pddl", text)
    domain, problem = load_task(DOMAIN_FILE, run.out / "problem.pddl")
    run.objects["task"] = (domain, problem)
    run.data["problem"] = {"file": "problem.pddl", "text": text, "domain": "domains/assembly/domain.pddl"}
    n_cons = text.count("sometime-before")
    return f"problem.pddl: {len(text.splitlines())} lines, {n_cons} sometime-before constraints"


def _scene_rng(run: Run) -> np.random.Generator:
    """The random generator of the workcell scene the demo executes in."""
    return np.random.default_rng([run.config.seed, 6])


def _reach(run: Run) -> dict[str, tuple[str, ...]]:
    """The left gripper's reach facts in the scene the plan will run in (executor.reach), so the
    problem claims nothing the robot cannot do."""
    import robots
    from executor.reach import reach_map, scene_objects
    from executor.sim.scene import random_setup
    from executor.teaching import cached

    cat = run.objects.get("catalogue") or _catalogue()
    script = run.objects["script"]
    setup = random_setup(cat, scene_objects(script, cat), _scene_rng(run))
    return dict(reach_map(robots.load("baxter"), cat, script, setup.placements, cached(cat), arms=["left"]).reach)


def stage_plan(run: Run) -> str:
    """Solve the problem with the configured planner; written as plan.pddl (IPC format)."""
    from planner.plans import format_plan
    from planner.solve import plan

    domain, problem = run.objects["task"]
    result = plan(domain, problem, planner=run.config.planner, timeout=run.config.timeout,
                  domain_file=str(DOMAIN_FILE), problem_file=str(run.out / "problem.pddl"))
    run.data["plan"] = result.to_json()
    if result.plan is None:
        raise _Negative(f"planner '{run.config.planner}' found no plan: {result.status}")
    write_atomic(run.out / "plan.pddl", format_plan(result.plan))
    run.objects["plan"] = result.plan
    return f"{len(result.plan.steps)} steps, cost {result.cost}, {result.time_s:.2f} s ({result.planner})"


def stage_validate(run: Run) -> str:
    """Validate the plan against the problem (preconditions, goal, constraints, preferences)."""
    from planner.validate import validate

    domain, problem = run.objects["task"]
    v = validate(domain, problem, run.objects["plan"])
    run.data["validation"] = v.to_json()
    if not v.valid:
        assert v.failure is not None
        raise _Negative(f"the plan does not validate: step {v.failure.step}: {v.failure.reason}")
    return f"valid; {len(v.violated)} preferences violated"


def stage_execute(run: Run) -> str:
    """Execute the plan on the simulated Baxter (teacher primitives, cached); execution.json + key frames."""
    import robots
    from executor.execution import new_executor, prepare
    from executor.report import Cause, ExecutionReport, Failure, write_report
    from executor.teaching import cached, primitives_summary

    cat = run.objects.get("catalogue") or _catalogue()
    task = prepare(run.objects["plan"], run.objects["script"], cat, lambda: cached(cat))
    run.objects["primitives"] = prims = task.primitives
    seed = run.config.seed
    executor = new_executor(task, robots.load("baxter"), _scene_rng(run), seed)
    try:
        if not run.config.replan:  # closed loop: the first look checks the plan against the scene, and replans
            executor.check_reachable(task.steps)
    except ExecutionError as err:
        # the goals are the learned scripts', not the user's input: in the demo this is a failed execution
        why = Failure(None, None, Cause.UNREACHABLE, one_line(str(err)), when="reachability check before execution")
        doc = {**ExecutionReport.not_started(why).to_json(), "seed": seed}
        write_report(run.out / "execution.json", doc)
        run.data["execution"] = doc
        raise ExecutionFailed(f"execution not started: {one_line(str(err))}") from None
    # the simulation keeps this process busy: a second one draws the GMR figures and the key frames
    aside = aside_worker()
    gmr = None if aside is None else aside.submit(draw_gmr, prims, str(run.out / "figures"))
    frames = KeyFrames(executor, run.out / "figures" / "keyframes", small=run.config.quick, pool=aside)
    executor.on_keyframe = frames
    frames("start")
    try:
        report = _run_plan(run, executor, task.steps)
        frames("end")
    finally:
        frames.close()
        if aside is not None:
            run.objects["gmr_figures"] = drawn(gmr)
            aside.shutdown(wait=True, cancel_futures=True)
    doc = {**report.to_json(), "seed": seed, "primitives": primitives_summary(prims),
           "key_frames": [p.relative_to(run.out).as_posix() for p in frames.paths],
           "render_error": frames.error or None}
    write_report(run.out / "execution.json", doc)
    run.data["execution"] = doc
    for p in frames.shown():
        run.figure("execute", p)
    done = sum(s.success for s in report.steps)
    if not report.success:
        f = report.failure
        assert f is not None
        raise ExecutionFailed(f"execution failed at plan step {f.step} ({f.action}): {f.cause}: {f.detail}")
    loop = report.extra.get("replanning")
    replans = "" if loop is None else f"; {len(loop['replans'])} replan(s), audit {'valid' if loop['audit']['valid'] else 'INVALID'}"
    return (f"{done}/{len(report.steps)} executed steps reached their postcondition; real-time factor "
            f"{report.real_time_factor:.2f}{replans}")


def _run_plan(run: Run, executor: Any, steps: Any) -> Any:
    """The plan's execution report: closed loop (executor.closed_loop) unless --no-replan."""
    if not run.config.replan:
        return executor.execute(steps)
    from executor.closed_loop import ClosedLoop, LoopConfig

    domain, problem = run.objects["task"]
    config = LoopConfig(planner=run.config.planner, timeout=run.config.timeout)
    loop = ClosedLoop(executor, domain, problem, run.objects["script"], config=config)
    return loop.run(run.objects["plan"], steps).report


def stage_figures(run: Run) -> str:
    """The report's PNG figures: recognition overlays, confusion matrices, registrations, GMR plots."""
    from pad import report

    written = report.write_figures(run)
    return f"{written} figures"


#: (name, title, function) in pipeline order.
STAGES: list[tuple[str, str, Stage]] = [
    ("demonstration", "Simulated demonstration on the rig", stage_demonstration),
    ("recognition", "Object recognition", stage_recognition),
    ("actions", "Action recognition", stage_actions),
    ("scripts", "Assembly states and skill scripts", stage_scripts),
    ("problem", "PDDL 3.0 problem", stage_problem),
    ("plan", "Plan", stage_plan),
    ("validate", "Validation", stage_validate),
    ("execute", "Execution on the simulated Baxter", stage_execute),
    ("figures", "Figures", stage_figures),
]


class _Negative(PadError):
    """A negative answer (no plan, invalid plan): exit 1."""

    exit_code = 1


class ExecutionFailed(ExecutionError):
    """The robot did not reach a step's postcondition: a negative answer, exit 1."""

    exit_code = 1


# ----------------------------------------------------------------------------------- driver


def run_demo(
    config: DemoConfig,
    *,
    on_start: Callable[[str, str], None] | None = None,
    on_end: Callable[[StageRecord], None] | None = None,
    stages: list[tuple[str, str, Stage]] | None = None,
) -> Run:
    """Run every stage in order, writing the report after each; stops at the first failure (no raise)."""
    prepare_out(config.out)
    run = Run(config)
    run.data["host"] = {"cpus": os.cpu_count(), "load_start": load_average()}
    todo = stages if stages is not None else STAGES
    pool = _start_workers(run, todo)
    try:
        run_stages(run, todo, on_start, on_end)
    finally:
        if pool is not None:
            if run.stopped is not None:  # stopped early: do not wait for the work queued aside
                for proc in list(getattr(pool, "_processes", {}).values()):
                    proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
        run.objects.pop("pool", None)
    if run.stopped is not None and stages is None:
        _salvage_figures(run)
    return run


def _start_workers(run: Run, todo: list[tuple[str, str, Stage]]) -> Any:
    """Two worker processes for the run (2 cores), with the work that needs no earlier stage queued.

    First the HMM training (or loading) into the user cache, then the recognition's rig templates
    (one job per catalogue object); the demonstration's scans queue behind them and the
    recognition's search reuses the workers. None when processes cannot be started here.
    """
    from platformdirs import user_cache_dir

    from domains.catalogue import load_catalogue
    from learning.evidence import rig_templates
    from pad.runner import worker_pool

    fns = {fn for _, _, fn in todo}
    if not fns & {stage_demonstration, stage_recognition, stage_actions}:
        return None
    try:
        pool = worker_pool(2, blas_threads=1)  # two workers fill the two cores
    except OSError:  # no processes here: every stage runs in this process
        return None
    try:
        if stage_actions in fns:
            run.objects["hmm_training"] = pool.submit(_warm_hmm_cache, str(Path(user_cache_dir("pad")) / "models"))
        if stage_recognition in fns:
            # one object per job: rig_templates scans each object on its own, so the union is the same
            cache = _template_cache()
            run.objects["templates"] = {oid: pool.submit(rig_templates, [oid], cache_dir=cache)
                                        for oid in load_catalogue().ids()}
    except OSError:  # the workers would not start: every stage runs in this process
        pool.shutdown(wait=False, cancel_futures=True)
        run.objects.pop("hmm_training", None)
        run.objects.pop("templates", None)
        return None
    run.objects["pool"] = pool
    return pool


def _template_cache() -> Path:
    """Where the rig's recognition templates are kept once rendered (the user cache)."""
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("pad")) / "templates"


def _warm_hmm_cache(cache_dir: str) -> None:
    """Worker: learning.action_models.trained_hmm into the cache (the actions stage then loads it)."""
    from learning.action_models import trained_hmm

    trained_hmm(seed=0, cache_dir=cache_dir)


def _salvage_figures(run: Run) -> None:
    """After a stop, still draw the figures of what did run (the stop record stays the verdict)."""
    from pad import report

    try:
        n = report.write_figures(run)
        run.data.setdefault("notes", []).append(f"{n} figures drawn from the stages that ran before the stop.")
    except (PadError, OSError, ValueError) as err:
        run.data.setdefault("notes", []).append(f"figures not drawn: {one_line(str(err))}")
    report.write_report(run)


# ----------------------------------------------------------------------------------- helpers


def _catalogue() -> Any:
    from domains.catalogue import load_catalogue

    return load_catalogue()
