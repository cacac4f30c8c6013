"""`pad demo`: the end-to-end pipeline, its report folder, partial reports and exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from domains.errors import EngineError, InputError
from pad import aside, demo, report
from pad import truth as truth_checks
from pad.cli import app

runner = CliRunner()


def _ok(name: str):  # noqa: ANN202 - a stage factory for the tests
    def stage(run: demo.Run) -> str:
        run.data.setdefault("ran", []).append(name)
        return f"{name} done"

    return stage


def _fails(err: Exception):  # noqa: ANN202
    def stage(run: demo.Run) -> str:
        raise err

    return stage


def test_stops_at_failing_stage_and_keeps_partial_report(tmp_path: Path) -> None:
    stages = [("one", "First", _ok("one")), ("two", "Second", _fails(EngineError("planner crashed"))),
              ("three", "Third", _ok("three"))]
    run = demo.run_demo(demo.DemoConfig(out=tmp_path / "r"), stages=stages)
    assert demo.exit_code(run) == 3
    assert run.data["ran"] == ["one"]  # the stage after the failure did not run
    md = (tmp_path / "r" / "index.md").read_text()
    assert "stopped at stage two: planner crashed" in md
    assert "| First | ok |" in md and "| Second | failed |" in md and "Third" not in md
    html_page = (tmp_path / "r" / "index.html").read_text()
    assert "stopped at stage two: planner crashed" in html_page
    summary = json.loads((tmp_path / "r" / "demo.json").read_text())
    assert summary["stopped"] == {"stage": "two", "reason": "planner crashed", "exit_code": 3}


def test_report_is_rewritten_after_every_stage(tmp_path: Path) -> None:
    seen = []

    def look(run: demo.Run) -> str:
        seen.append((run.out / "index.md").read_text())
        return "looked"

    demo.run_demo(demo.DemoConfig(out=tmp_path / "r"), stages=[("a", "Alpha", _ok("a")), ("b", "Beta", look)])
    assert "| Alpha | ok |" in seen[0]  # written before the second stage started


@pytest.mark.parametrize(("err", "code"), [(demo.ExecutionFailed("step 3 hammering: torque"), 1),
                                           (InputError("bad folder"), 2), (EngineError("boom"), 3)])
def test_cli_exit_code_is_the_failed_stages(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, err: Exception,
                                            code: int) -> None:
    monkeypatch.setattr(demo, "STAGES", [("demonstration", "Demo", _ok("d")), ("execute", "Execute", _fails(err))])
    res = runner.invoke(app, ["demo", "--out", str(tmp_path / "r"), "--json"])
    assert res.exit_code == code
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["status"] == "stopped" and out["stopped"]["stage"] == "execute"
    assert out["stopped"]["exit_code"] == code
    assert f"stopped at stage execute: {err}" in (tmp_path / "r" / "index.md").read_text()


def test_refuses_a_non_empty_folder_that_is_not_a_report(tmp_path: Path) -> None:
    (tmp_path / "mine.txt").write_text("precious")
    res = runner.invoke(app, ["demo", "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "not a previous `pad demo` report" in res.stderr
    assert (tmp_path / "mine.txt").read_text() == "precious"


def test_rerun_replaces_a_previous_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(demo, "STAGES", [("demonstration", "Demo", _ok("d"))])
    out = tmp_path / "r"
    assert runner.invoke(app, ["demo", "--out", str(out), "--json"]).exit_code == 0
    (out / "plan.pddl").write_text("(old)\n")
    assert runner.invoke(app, ["demo", "--out", str(out), "--json"]).exit_code == 0
    assert not (out / "plan.pddl").exists()  # a stale artefact of the earlier run is gone


def test_html_page_escapes_text_and_links_only_local_files() -> None:
    page = [report.Block("h1", "a <b> & c"), report.Block("p", "**bold** `x<y`"),
            report.Block("table", rows=(("h",), ("<script>alert(1)</script>",))),
            report.Block("images", rows=(("figures/a b.png", "a \"quoted\" caption"),))]
    text = report.to_html(page)
    assert "<script>" not in text and "&lt;script&gt;" in text
    assert "<strong>bold</strong>" in text and "<code>x&lt;y</code>" in text
    assert 'src="figures/a b.png"' in text and "http" not in text
    md = report.to_markdown(page)
    assert "| <script>alert(1)</script> |" in md and "![a \"quoted\" caption](figures/a b.png)" in md


def test_problem_plan_and_validation_stages_on_a_given_script(tmp_path: Path) -> None:
    """The planning half of the pipeline on a skill script built here (the bundled Table 4 steps)."""
    from perception.sim.demonstration import scenario_script

    def given_script(run: demo.Run) -> str:
        run.objects["script"] = scenario_script("paper")  # a test input, not the learner's output
        return "given"

    stages = [("scripts", "Scripts", given_script), *[s for s in demo.STAGES if s[0] in ("problem", "plan", "validate")]]
    run = demo.run_demo(demo.DemoConfig(out=tmp_path / "r"), stages=stages)
    assert demo.exit_code(run) == 0, run.stopped
    assert "(:constraints" in (tmp_path / "r" / "problem.pddl").read_text()
    plan_text = (tmp_path / "r" / "plan.pddl").read_text()
    assert "(inserting bolt baseboard left-gripper)" in plan_text
    assert plan_text.index("(hammering bolt") < plan_text.index("(wrenching bolt")
    assert run.data["validation"]["valid"] is True
    md = (tmp_path / "r" / "index.md").read_text()
    assert "## 6. Plan" in md and "valid: **yes**" in md


@pytest.mark.slow
def test_quick_demo_exits_0_and_writes_every_artefact(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    res = runner.invoke(app, ["demo", "--quick", "--out", str(out), "--json"])
    summary = json.loads((out / "demo.json").read_text())
    assert res.exit_code == 0, summary["stopped"]
    for name in demo.ARTEFACTS:
        assert (out / name).is_file(), name
    figures = {Path(p).name for ps in summary["figures"].values() for p in ps}
    assert {"recognition-overlays.png", "confusion-objects.png", "confusion-actions.png",
            "registration-overlays.png"} <= figures
    assert any(f.startswith("gmr-") for f in figures)
    keyframes = [Path(p) for ps in summary["figures"].values() for p in ps if Path(p).parent.name == "keyframes"]
    assert keyframes and all(p.suffix == ".png" for p in keyframes)
    execution = json.loads((out / "execution.json").read_text())
    assert execution["success"] and all(s["success"] for s in execution["steps"])


def test_figures_are_drawn_from_the_stages_data(tmp_path: Path) -> None:
    import numpy as np

    run = demo.Run(demo.DemoConfig(out=tmp_path))
    run.data["recognition"] = {"objects": [{"shown": "bolt", "recognised": "bolt"}, {"shown": "nut", "recognised": "bolt"}]}
    run.data["actions"] = {"segments": [{"start": 0, "end": 10, "action": "inserting"},
                                        {"start": 20, "end": 30, "action": "screwing"}]}
    run.objects["truth"] = {"segments": [{"start": 1, "end": 9, "action": "inserting"},
                                         {"start": 21, "end": 29, "action": "aligning"},
                                         {"start": 50, "end": 60, "action": "hammering"}]}
    pts = np.random.default_rng(0).uniform(-0.05, 0.05, (200, 3))
    run.objects["recognition_overlays"] = [("bolt", pts, pts, np.eye(4), "bolt", 0.9)]
    run.objects["registrations"] = [("step 1", pts, pts + 0.01)]
    assert report.write_figures(run) == 4
    names = {Path(p).name for ps in run.figures.values() for p in ps}
    assert names == {"recognition-overlays.png", "confusion-objects.png", "confusion-actions.png",
                     "registration-overlays.png"}
    assert all((tmp_path / p).read_bytes()[:4] == b"\x89PNG" for ps in run.figures.values() for p in ps)


def test_key_frames_drawn_in_a_worker_are_the_ones_drawn_in_process(tmp_path: Path) -> None:
    import numpy as np

    import robots
    from domains.catalogue import load_catalogue
    from executor.run import Executor
    from executor.sim.scene import random_setup
    from pad.runner import worker_pool

    cat = load_catalogue()
    ex = Executor(cat, random_setup(cat, ["baseboard", "bolt"], np.random.default_rng(0)), {}, robot=robots.load("baxter"))
    here = aside.KeyFrames(ex, tmp_path / "here", small=True)
    with worker_pool(1) as pool:
        away = aside.KeyFrames(ex, tmp_path / "aside", small=True, pool=pool)
        for label in ("start", "moved"):
            here(label)
            away(label)  # the state is taken now, drawn later: the move below must not show in it
            T = ex.world.pose("bolt")
            T[2, 3] += 0.08
            ex.world.set_object_pose("bolt", T)
        away.close()
    here.close()
    if here.error:
        pytest.skip(f"no off-screen rendering here: {here.error}")
    assert not away.error
    assert [p.name for p in away.paths] == [p.name for p in here.paths] == ["000-start.png", "001-moved.png"]
    assert [p.read_bytes() for p in away.paths] == [p.read_bytes() for p in here.paths]
    assert away.paths[0].read_bytes() != away.paths[1].read_bytes()


def test_key_frames_after_one_that_failed_aside_are_dropped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from concurrent.futures import ThreadPoolExecutor
    from types import SimpleNamespace

    def render(state: bytes, path: str, width: int, height: int) -> None:
        if "broken" in path:
            raise RuntimeError("no GL context")
        Path(path).write_bytes(state)

    monkeypatch.setattr(aside, "_render_state", render)
    ex = SimpleNamespace(world=SimpleNamespace(data={"t": 0}))
    with ThreadPoolExecutor(1) as pool:
        frames = aside.KeyFrames(ex, tmp_path / "kf", small=True, pool=pool)
        for label in ("start", "broken", "after"):
            frames(label)
        frames.close()
    assert [p.name for p in frames.paths] == ["000-start.png"]
    assert frames.error == "RuntimeError: no GL context"
    assert sorted(p.name for p in (tmp_path / "kf").iterdir()) == ["000-start.png"]


def test_rig_templates_of_one_object_per_job_are_the_library() -> None:
    import numpy as np

    from learning.evidence import rig_templates

    together = rig_templates(["bolt", "nut"])
    apart = {**rig_templates(["bolt"]), **rig_templates(["nut"])}
    assert list(together) == list(apart)
    for oid, views in together.items():
        assert len(views) == len(apart[oid]) and all(np.array_equal(a, b) for a, b in zip(views, apart[oid], strict=True))


def test_rig_templates_from_the_cache_are_the_rendered_ones(tmp_path: Path) -> None:
    import numpy as np

    from learning.evidence import rig_templates

    fresh = rig_templates(["nut"])
    first = rig_templates(["nut"], cache_dir=tmp_path)
    (entry,) = tmp_path.glob("nut-*.npz")
    again = rig_templates(["nut"], cache_dir=tmp_path)
    for views in (first["nut"], again["nut"]):
        assert len(views) == len(fresh["nut"]) and all(np.array_equal(a, b) for a, b in zip(views, fresh["nut"], strict=True))
    rig_templates(["nut"], cache_dir=tmp_path, seed=7)  # another seed is another entry
    assert len(list(tmp_path.glob("nut-*.npz"))) == 2
    entry.write_bytes(b"not an npz")  # a broken entry is rendered again, over it
    mended = rig_templates(["nut"], cache_dir=tmp_path)
    assert all(np.array_equal(a, b) for a, b in zip(mended["nut"], fresh["nut"], strict=True))
    assert np.load(entry).files


def test_cli_shows_stage_table_and_report_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(demo, "STAGES", [("demonstration", "Simulated demonstration", _ok("d"))])
    res = runner.invoke(app, ["demo", "--out", str(tmp_path / "r")])
    assert res.exit_code == 0
    assert "Simulated demonstration" in res.stderr and "d done" in res.stderr
    assert f"report: {tmp_path / 'r' / 'index.html'}" in res.stdout


def test_learned_steps_are_compared_with_the_truth_in_mm_and_deg() -> None:
    import numpy as np

    from perception.sim.demonstration import scenario_script

    script = scenario_script("paper")
    truth = {"steps": [{"action": s.action, "tool": s.tool, "part": s.part, "reference": s.reference,
                        "state": s.state.matrix.tolist()} for s in script.steps]}
    moved = np.array(truth["steps"][0]["state"])
    moved[0, 3] += 0.004  # 4 mm off in x
    truth["steps"][0]["state"] = moved.tolist()
    truth["steps"][1]["part"] = "screw"
    rows = truth_checks.compare_steps(script, truth)
    assert rows[0]["error_mm"] == pytest.approx(4.0, abs=1e-6) and rows[0]["within_3mm_3deg"] is False
    assert rows[1]["matches_truth"] is False and rows[1]["differs_from_truth"] == {"part": "screw"}
    assert all(r["within_3mm_3deg"] and r["error_deg"] == pytest.approx(0.0, abs=1e-6) for r in rows[1:])
    assert "part is screw" in report.to_markdown(
        [b for b in report.blocks(_run_with_scripts(rows)) if b.kind == "table"][-1:])


def _run_with_scripts(rows: list[dict]) -> demo.Run:
    run = demo.Run(demo.DemoConfig(out=Path(".")))
    run.data["scripts"] = {"steps": rows}
    return run


def test_report_explains_an_execution_refused_before_it_started() -> None:
    run = demo.Run(demo.DemoConfig(out=Path(".")))
    run.data["execution"] = {"success": False, "steps": [], "failure": {
        "step": None, "cause": "unreachable", "detail": "goal out of reach", "when": "reachability check"}}
    md = report.to_markdown(report.blocks(run))
    assert "success: **no**; nothing was simulated" in md
    assert "Failure at reachability check: unreachable: goal out of reach" in md


def test_a_stage_that_differs_from_the_truth_warns_and_the_run_goes_on(tmp_path: Path) -> None:
    def spotted(run: demo.Run) -> str:
        run.objects["truth"] = {"segments": [{"start": 0, "end": 10, "action": "aligning", "t_start": 0.0,
                                              "t_end": 0.5}]}
        run.data["actions"] = {"segments": [{"start": 0, "end": 10, "action": "inserting", "posterior": 0.5,
                                             "t_start_s": 0.0, "t_end_s": 0.5}], "evidence": "test"}
        return "1 action: inserting"

    run = demo.run_demo(demo.DemoConfig(out=tmp_path / "r"),
                        stages=[("actions", "Actions", spotted), ("next", "Next", _ok("next"))])
    assert run.stopped is None and demo.exit_code(run) == 0
    assert [r.status for r in run.records] == ["warning", "ok"]
    assert run.records[0].warnings == ("action 1 spotted as inserting (posterior 0.50), demonstrated aligning",)
    md = (tmp_path / "r" / "index.md").read_text(encoding="utf-8")
    assert "| Actions | warning |" in md and "**warning**: action 1 spotted" in md
    assert "| 1 | 0-10 | 0.0-0.5 | inserting | 0.500 | aligning (**differs**) | N/A |" in md
    assert demo.summary_json(run)["status"] == "warning"
