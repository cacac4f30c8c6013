"""From a demonstration folder to skill scripts: reading, objects, actions, the part/reference rule.

Registration and state estimation are replaced by a small translation-only ICP (the scenes
here only translate) so the rule itself is tested quickly; the real perception stack runs in
the slow end-to-end test.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from domains.catalogue import load_catalogue
from domains.errors import InputError, RecognitionError
from domains.problem import build_problem
from domains.skills import SkillScript
from learning.actions.spotting import Segment
from learning.induce import (
    RecognisedObject,
    SpottedAction,
    changed_points,
    induce,
    read_demo_folder,
    recognise_objects,
    spot_actions,
)
from perception.io import write_cloud
from perception.skeleton import SkeletonStream, write_skeleton

CAT = load_catalogue()


# ------------------------------------------------------------------ synthetic geometry


def _box(sx: float, sy: float, sz: float, step: float = 0.003) -> np.ndarray:
    g = [np.arange(-s / 2, s / 2 + 1e-9, step) for s in (sx, sy, sz)]
    pts = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)
    lo, hi = -np.array([sx, sy, sz]) / 2, np.array([sx, sy, sz]) / 2
    on = np.any(np.isclose(pts, lo, atol=step / 2) | np.isclose(pts, hi, atol=step / 2), axis=1)
    return pts[on]


def _cylinder(r: float, h: float, step: float = 0.002) -> np.ndarray:
    zs = np.arange(0.0, h + 1e-9, step)
    n = max(int(2 * np.pi * r / step), 8)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    side = np.array([[r * np.cos(t), r * np.sin(t), z] for z in zs for t in a])
    return side


BOARD = _box(0.20, 0.10, 0.02, step=0.004)  # centred: top face at z = 0.01
BOLT = _cylinder(0.005, 0.040)  # frame at the bottom centre
NUT = _box(0.016, 0.016, 0.006) + [0, 0, 0.003]  # frame at the bottom centre


def _at(points: np.ndarray, xyz: tuple[float, float, float]) -> np.ndarray:
    return points + np.asarray(xyz)


#: Steps of the synthetic task (board frame = turntable frame): bolt in, bolt hammered, nut on.
BOLT_IN, BOLT_DOWN, NUT_ON = (0.043, 0.0, 0.01), (0.043, 0.0, 0.01 - 0.034), (-0.045, 0.0, 0.01)
STATES = [
    np.vstack([BOARD, _at(BOLT, BOLT_IN)]),
    np.vstack([BOARD, _at(BOLT, BOLT_DOWN)]),
    np.vstack([BOARD, _at(BOLT, BOLT_DOWN), _at(NUT, NUT_ON)]),
]


def _icp_translation(src: np.ndarray, dst: np.ndarray, seed: int) -> tuple[np.ndarray, float]:
    """Translation-only trimmed ICP from identity and from the centroid offset; best fitness."""
    src, dst = np.asarray(src)[:, :3], np.asarray(dst)[:, :3]
    tree = cKDTree(dst)
    best = (np.eye(4), -1.0)
    for t0 in (np.zeros(3), dst.mean(0) - src.mean(0)):
        t = t0.copy()
        for _ in range(15):
            d, j = tree.query(src + t)
            keep = d < max(np.percentile(d, 70), 1e-4)
            t = t + (dst[j[keep]] - (src + t)[keep]).mean(0)
        fit = float(np.mean(tree.query(src + t)[0] < 0.002))
        if fit > best[1]:
            T = np.eye(4)
            T[:3, 3] = t
            best = (T, fit)
    return best


def _fake_estimate(part, reference, assembled, *, part_frame, reference_frame, seed, **_kw):
    # like perception.state: the part is searched among the points the reference leaves
    T_ref, _ = _icp_translation(reference, assembled, seed)
    T_part, fit = _icp_translation(part, changed_points(reference, assembled, T_ref), seed)
    return np.linalg.inv(T_ref @ reference_frame) @ T_part @ part_frame, fit


def _stream(n: int = 200) -> SkeletonStream:
    t = np.arange(n) / 20.0
    return SkeletonStream(t, np.column_stack([np.sin(t), np.cos(t), 0 * t, t / 10]), ("a", "b", "c", "d"))


SCREW = _cylinder(0.004, 0.050)


def _write_folder(root: Path, *, states=STATES, truth: bool = True, screw: bool = False) -> Path:
    views = {"baseboard": BOARD, "bolt": BOLT, "nut": NUT, "hammer": _box(0.03, 0.12, 0.02)}
    if screw:
        views["screw"] = SCREW
    meta = {"format": "pad.demonstration/1", "camera": {"T_cam_turntable": np.eye(4).tolist()}, "views": {}}
    for k, pts in enumerate(views.values()):
        folder = f"obj{k}"  # folder names carry no identity: the recogniser decides
        write_cloud(root / "turntable" / folder / "view_00.ply", pts)
        meta["views"][folder] = [{"file": f"turntable/{folder}/view_00.ply", "angle_rad": 0.0}]
    for i, s in enumerate(states, start=1):
        write_cloud(root / "states" / f"step_{i}.ply", s)
    write_skeleton(root / "skeleton.npz", _stream())
    (root / "meta.json").write_text(json.dumps(meta))
    if truth:
        (root / "truth.json").write_text("{ this is not JSON: pad learn must never open it")
    return root


@dataclass
class _Det:
    name: str
    score: float


class _FakeFinder:
    """Recognises the synthetic objects by their point count and extent (a stand-in Recognizer)."""

    def __init__(self) -> None:
        self.refs = {"baseboard": BOARD, "bolt": BOLT, "nut": NUT, "hammer": _box(0.03, 0.12, 0.02),
                     "screw": SCREW}

    def __call__(self, view: np.ndarray) -> list[_Det]:
        ext = np.ptp(np.asarray(view)[:, :3], axis=0)
        out = []
        for name, ref in self.refs.items():
            gap = np.linalg.norm(np.sort(ext) - np.sort(np.ptp(ref, axis=0)))
            out.append(_Det(name, float(np.exp(-gap / 0.005))))
        return sorted(out, key=lambda d: -d.score)


def _objects(demo) -> list[RecognisedObject]:
    return recognise_objects(demo, _FakeFinder(), CAT)


ACTIONS = [SpottedAction(20, 60, "inserting", 0.9), SpottedAction(80, 120, "hammering", 0.8),
           SpottedAction(140, 180, "aligning", 0.7)]


# ------------------------------------------------------------------ tests


def test_reads_a_folder_without_touching_truth_json(tmp_path) -> None:
    demo = read_demo_folder(_write_folder(tmp_path))
    assert [o.folder for o in demo.objects] == ["obj0", "obj1", "obj2", "obj3"]
    assert len(demo.states) == 3 and demo.stream.angles.shape == (200, 4)


def test_recognises_objects_from_scans_not_folder_names(tmp_path) -> None:
    objs = _objects(read_demo_folder(_write_folder(tmp_path)))
    assert [(o.folder, o.name, o.kind) for o in objs] == [
        ("obj0", "baseboard", "part"), ("obj1", "bolt", "part"), ("obj2", "nut", "part"), ("obj3", "hammer", "tool")]
    assert all(0.0 < o.confidence <= 1.0 for o in objs)


def test_induces_parts_references_and_states_by_the_documented_rule(tmp_path) -> None:
    demo = read_demo_folder(_write_folder(tmp_path))
    script = induce(demo, _objects(demo), ACTIONS, CAT, register=_icp_translation, estimate=_fake_estimate)
    got = [(s.action, s.tool, s.part, s.reference, s.result) for s in script.steps]
    assert got == [
        ("inserting", None, "bolt", "baseboard", "cp1"),
        ("hammering", "hammer", "bolt", "baseboard", "cp2"),  # the moved part keeps its reference
        ("aligning", None, "nut", "cp2", "cp3"),  # a joining part takes the latest composite
    ]
    for step, truth in zip(script.steps, (BOLT_IN, BOLT_DOWN, NUT_ON), strict=True):
        assert np.allclose(step.state.matrix[:3, 3], truth, atol=0.003)  # the stand-in ICP is biased on overlaps
        assert np.allclose(step.state.matrix[:3, :3], np.eye(3))
    assert script.steps[1].confidence["action"] == 0.8 and script.steps[1].confidence["tool"] is not None
    # the script is valid JSON per the contract and feeds build_problem
    again = SkillScript.from_json(script.dumps())
    assert [s.part for s in again.steps] == ["bolt", "bolt", "nut"]
    pddl = build_problem(again)
    assert "(part-state bolt hammered-in)" in pddl and "(part-state nut aligned)" in pddl


def test_orderings_over_several_demonstrations_become_hard_and_preferences(tmp_path) -> None:
    demo = read_demo_folder(_write_folder(tmp_path / "a"))
    objs = _objects(demo)
    s1 = induce(demo, objs, ACTIONS, CAT, register=_icp_translation, estimate=_fake_estimate)
    # a second demonstration placing the nut first: bolt-then-nut is seen in 2 of 3 only
    swapped = [np.vstack([BOARD, _at(NUT, NUT_ON)]), np.vstack([BOARD, _at(NUT, NUT_ON), _at(BOLT, BOLT_IN)]),
               np.vstack([BOARD, _at(NUT, NUT_ON), _at(BOLT, BOLT_DOWN)])]
    demo_b = read_demo_folder(_write_folder(tmp_path / "b", states=swapped))
    acts_b = [SpottedAction(20, 60, "aligning", 0.9), SpottedAction(80, 120, "inserting", 0.8),
              SpottedAction(140, 180, "hammering", 0.7)]
    s2 = induce(demo_b, _objects(demo_b), acts_b, CAT, register=_icp_translation, estimate=_fake_estimate)
    assert [(s.part, s.reference) for s in s2.steps] == [("nut", "baseboard"), ("bolt", "cp1"), ("bolt", "cp1")]
    pddl = build_problem([s1, s1, s2])
    assert "(sometime-before (part-state bolt hammered-in) (part-state bolt inserted))" in pddl
    assert "preference" in pddl


def test_spotting_merges_split_actions_and_drops_the_weakest() -> None:
    segs = [Segment(0, 20, None, 0.9), Segment(20, 50, "inserting", 0.9), Segment(50, 55, None, 0.6),
            Segment(55, 80, "inserting", 0.7), Segment(80, 90, "sawing", 0.3), Segment(100, 160, "hammering", 0.8)]

    class _Rec:
        def spot(self, stream, part_probs=None, tool_probs=None):
            return segs

    got = spot_actions(_stream(), _Rec(), 2)
    assert [(a.start, a.end, a.action) for a in got] == [(20, 80, "inserting"), (100, 160, "hammering")]
    with pytest.raises(InputError, match="spotted 3 actions .* has 4 state models"):
        spot_actions(_stream(), _Rec(), 4)


@pytest.mark.parametrize(
    "breakage, match",
    [
        (lambda r: (r / "meta.json").unlink(), "meta.json: missing"),
        (lambda r: (r / "meta.json").write_text("[1, 2"), "not valid JSON"),
        (lambda r: (r / "skeleton.npz").unlink(), "missing skeleton.npz"),
        (lambda r: (r / "states" / "step_2.ply").unlink(), "step_2.ply is missing"),
        (lambda r: [p.unlink() for p in (r / "states").iterdir()], "no states/step_<i>.ply"),
        (lambda r: (r / "turntable" / "obj1" / "view_00.ply").unlink(), "view_00.ply: missing"),
    ],
)
def test_rejects_broken_folders(tmp_path, breakage, match) -> None:
    root = _write_folder(tmp_path)
    breakage(root)
    with pytest.raises(InputError, match=match):
        read_demo_folder(root)


def test_rejects_nan_and_mismatched_skeleton_streams(tmp_path) -> None:
    root = _write_folder(tmp_path)
    (root / "skeleton.npz").unlink()
    (root / "skeleton.csv").write_text("t,a,b\n0,0.1,nan\n0.05,0.1,0.2\n")
    with pytest.raises(InputError, match="NaN"):
        read_demo_folder(root)
    (root / "skeleton.csv").write_text("t,a,b\n0,0.1\n0.05,0.1,0.2\n")
    with pytest.raises(InputError):
        read_demo_folder(root)


def test_rejects_unrecognisable_objects_and_too_few_parts(tmp_path) -> None:
    demo = read_demo_folder(_write_folder(tmp_path))
    with pytest.raises(RecognitionError, match="no turntable object was recognised"):
        recognise_objects(demo, lambda view: [], CAT)



def test_unrecognised_objects_are_left_out_and_reported(tmp_path) -> None:
    demo = read_demo_folder(_write_folder(tmp_path))
    finder = _FakeFinder()
    blind = lambda view: [] if np.ptp(view[:, 1]) > 0.11 else finder(view)  # noqa: E731 - misses the hammer
    objs = recognise_objects(demo, blind, CAT)
    assert [o.folder for o in objs] == ["obj0", "obj1", "obj2"]
    script = induce(demo, objs, ACTIONS, CAT, register=_icp_translation, estimate=_fake_estimate)
    assert script.steps[1].tool == "hammer" and script.steps[1].confidence["tool"] == 0.0
    assert script.meta["folders_not_recognised"] == ["obj3"] and script.meta["tools_not_seen"] == ["hammer"]
    objs = [o for o in _objects(demo) if o.name in ("baseboard", "hammer")]
    with pytest.raises(InputError, match="at least two"):
        induce(demo, objs, ACTIONS, CAT, register=_icp_translation, estimate=_fake_estimate)
    with pytest.raises(InputError, match="2 actions for 3 state models"):
        induce(demo, _objects(demo), ACTIONS[:2], CAT, register=_icp_translation, estimate=_fake_estimate)


def test_a_part_joining_onto_another_is_not_taken_for_moving_it(tmp_path) -> None:
    # step 4: a screw goes into the nut and hides the nut's top face around it (occlusion)
    top = _at(NUT, NUT_ON)
    hidden = top[:, 2] > NUT_ON[2] + 0.003  # its upper half, hidden under the screw head
    screw_at = (NUT_ON[0], NUT_ON[1], NUT_ON[2] + 0.002)
    states = [*STATES, np.vstack([BOARD, _at(BOLT, BOLT_DOWN), top[~hidden], _at(SCREW, screw_at)])]
    demo = read_demo_folder(_write_folder(tmp_path, states=states, screw=True))
    acts = [*ACTIONS, SpottedAction(185, 199, "inserting", 0.6)]
    script = induce(demo, _objects(demo), acts, CAT, register=_icp_translation, estimate=_fake_estimate)
    assert hidden.sum() > 30
    assert [(s.part, s.reference) for s in script.steps][-1] == ("screw", "cp3")


def test_bare_hand_actions_are_re_decided_by_the_steps_part() -> None:
    from learning.action_models import part_relabeler
    from learning.actions.bayes import ActionPriors

    priors = ActionPriors.from_sequences(
        [[("inserting", "bolt", None), ("aligning", "nut", None), ("hammering", "bolt", "hammer")]] * 5
    )
    relabel = part_relabeler(priors)
    alike = {"inserting": 0.5, "aligning": 0.45, "hammering": 0.05}
    act = SpottedAction(0, 40, "inserting", 0.5, alike)
    assert relabel(act, "nut")[0] == "aligning"
    assert relabel(act, "bolt")[0] == "inserting"
    tool_act = SpottedAction(0, 40, "hammering", 0.7, {"hammering": 0.7, "inserting": 0.3})
    assert relabel(tool_act, "nut") == ("hammering", 0.7)  # a tool action keeps its label
    assert relabel(act, "unknown-part") == ("inserting", 0.5)


class _AlwaysSomeAction:
    """A spotter whose window models never say "no action": resting windows look like aligning
    (what the paper HMMs did on simulated idle time), windows in a true action like that action."""

    labels = ["aligning", "hammering", "inserting"]

    def __init__(self, segments) -> None:
        self.segments = segments

    def window_decisions(self, angles, part_probs=None, tool_probs=None, window=15, rate_hz=20.0):
        n = angles.shape[0] - window + 1
        post = np.tile([0.8, 0.1, 0.1], (n, 1))
        for a, b, action in self.segments:
            k = self.labels.index(action)
            post[max(a - window // 2, 0):max(b - window // 2, 0)] = np.roll([0.8, 0.1, 0.1], k)
        return np.argmax(post, axis=1), post

    def spot(self, stream, part_probs=None, tool_probs=None, *, min_frames=10):
        from learning.actions.spotting import spot

        return spot(self, stream, part_probs, tool_probs, window=15, min_frames=min_frames)


def test_resting_arm_is_not_spotted_as_an_action() -> None:
    from perception.sim.human import simulate_session

    s = simulate_session(["inserting", "hammering"], subject=1, seed=3)
    got = spot_actions(s.stream, _AlwaysSomeAction(s.segments), 2)
    assert [a.action for a in got] == ["inserting", "hammering"]
    for act, (a, b, _) in zip(got, s.segments, strict=True):
        assert act.start <= a and b <= act.end and (act.end - act.start) < 2 * (b - a) + 60


def test_hmm_cache_key_carries_the_code_version(tmp_path, monkeypatch) -> None:
    from learning import action_models as ind

    v = ind.model_version()
    assert v.startswith(f"v{ind.MODEL_VERSION}-") and v == ind.model_version()
    monkeypatch.setattr(ind, "MODEL_VERSION", ind.MODEL_VERSION + 1)
    assert ind.model_version() != v
    stale = tmp_path / "actions-paper-s0-n20"  # what older code wrote: must not be picked up
    stale.mkdir()
    (stale / "model.json").write_text("{}")
    loaded = []
    monkeypatch.setattr("learning.actions.hmm.HMMClassifier.load", classmethod(lambda cls, d: loaded.append(d)))
    monkeypatch.setattr("learning.actions.hmm.HMMClassifier.fit", lambda self, s, lab: self)
    monkeypatch.setattr("learning.actions.hmm.HMMClassifier.save", lambda self, d: d)
    ind.trained_hmm(seed=0, cache_dir=tmp_path, per_action=1)
    assert loaded == []


def test_pad_learns_recogniser_normalises_streams_like_table3s() -> None:
    # `pad learn` and Table 3 must score streams the same way: the trainer's rest posture and a
    # back-off chosen on the training tasks (was: no posture, the default back-off).
    import numpy as np

    from learning import action_models as ind
    from learning.actions.bayes import ALPHA_GRID
    from learning.actions.hmm import HMMClassifier
    from learning.reproduce import train
    from perception.sim.human import ACTIONS, simulate_action

    seqs = [simulate_action(a, subject=0, seed=i) for i, a in enumerate(ACTIONS)]
    hmm = HMMClassifier.paper(seed=0).fit(seqs, list(ACTIONS))
    rec = ind.action_recognizer(hmm, seed=0)
    assert rec.priors is not None and rec.priors.alpha in ALPHA_GRID
    assert rec.rest_posture is not None
    np.testing.assert_allclose(rec.rest_posture, train(0, 0, 3, "paper-table1").rest_posture)
