"""perception.recognition on simulated rig scans: the cases the learning evidence missed."""

from __future__ import annotations

import numpy as np
import pytest

from perception.recognition import Recognizer
from perception.registration import occupied_voxels, point_spacing
from perception.segments import clusters
from perception.templates import MIN_KEYPOINTS, _object_voxel


def test_clusters_closer_than_the_gap_are_joined() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(0.0, 0.03, size=(300, 3))
    b = a + [0.045, 0.0, 0.0]  # 1.5 cm from a: a shiny tool's pieces after depth dropouts
    c = a + [0.2, 0.0, 0.0]  # another object, far away
    pts = np.vstack([a, b, c])
    assert len(clusters(pts, 0.003)) == 3
    joined = clusters(pts, 0.003, gap=0.025)
    assert sorted(len(j) for j, _ in joined) == [300, 600]
    big = max(joined, key=lambda j: len(j[0]))
    assert sorted(np.bincount(big[1]).tolist()) == [300, 300]  # its two pieces stay known


def test_pieces_stay_apart_when_the_sensor_saw_through_their_gap() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(0.0, 0.03, size=(300, 3))
    b = a + [0.045, 0.0, 0.0]
    # A red block 1.5 cm beside a saw: the turntable is seen between them (every midpoint).
    apart = clusters(np.vstack([a, b]), 0.003, gap=0.025, seen=len)
    assert sorted(len(j) for j, _ in apart) == [300, 300]
    # A dropout strip on a shiny tool: nothing seen behind the gap.
    assert len(clusters(np.vstack([a, b]), 0.003, gap=0.025, seen=lambda m: 0)) == 1


def test_a_block_beside_an_object_is_not_merged_with_it() -> None:
    from perception.reproduce import TABLE1

    # Full protocol trials where a red block stands 1 cm beside the g-clamp and beside the
    # wrench: joined into one cluster with it, neither object was found.
    specs = TABLE1.trials(False, 0)
    for i in (119, 617):
        result = TABLE1.run(specs[i])
        assert result["correct"], result


def test_support_is_the_turntable_seen_past_a_big_object_not_a_plane_through_object_tops() -> None:
    from perception.reproduce import TABLE1

    # 298: a drill standing on the turntable hides so much of it that the top's visible part
    # spans 0.196 m (it was kept, and a wrench found on it). 350: a plane through the tops of a
    # wood planer and two red blocks was taken for a support and cut the planer away.
    specs = TABLE1.trials(False, 0)
    for i in (298, 350):
        result = TABLE1.run(specs[i])
        assert result["correct"] and not result["false_positives"], result


def test_a_thin_sparse_object_gets_a_finer_voxel() -> None:
    rng = np.random.default_rng(1)
    # A 20 cm by 1.5 cm strip of 250 points: at 1/25 of its diagonal it has ~50 keypoints.
    strip = np.column_stack([rng.uniform(0, 0.2, 250), rng.uniform(0, 0.015, 250), np.zeros(250)])
    voxel = _object_voxel([strip])
    assert voxel < 0.2 / 25
    assert occupied_voxels(strip, voxel) > occupied_voxels(strip, 0.2 / 25)
    # Finer until it has enough keypoints or one more step would go below 1.5 point spacings.
    assert occupied_voxels(strip, voxel) >= MIN_KEYPOINTS or voxel / 1.2 < 1.5 * point_spacing(strip)


@pytest.fixture(scope="module")
def rig() -> tuple[object, object]:
    from learning.evidence import rig_scan, rig_templates

    return rig_scan, rig_templates


def test_finds_the_sparse_shiny_wrench(rig: tuple[object, object]) -> None:
    rig_scan, rig_templates = rig
    # Seed 2: the wrench's 220 points fall apart into three pieces 7-19 mm apart (the
    # recogniser found nothing there before clusters were joined).
    rec = Recognizer(rig_templates(["wrench"]), seed=0)  # type: ignore[operator]
    dets = rec.find(rig_scan("wrench", 2))  # type: ignore[operator]
    assert [d.name for d in dets][:1] == ["wrench"]


@pytest.mark.slow
def test_drill_is_not_taken_for_a_screwdriver_along_its_body(rig: tuple[object, object]) -> None:
    rig_scan, rig_templates = rig
    rec = Recognizer(rig_templates(["drill", "screwdriver"]), seed=0)  # type: ignore[operator]
    for seed in (2, 3):  # a screwdriver fits the drill's body at 0.95, explaining half of it
        dets = rec.find(rig_scan("drill", seed))  # type: ignore[operator]
        assert dets and dets[0].name == "drill"


def test_support_footprint_covers_a_bay_an_object_hides_at_the_edge() -> None:
    from perception.support import above_support

    rng = np.random.default_rng(2)
    # A 40 cm turntable disc seen with a bay open to its edge (the shadow of a big object
    # standing near the edge), and that object's points above the bay.
    disc = rng.uniform(-0.2, 0.2, size=(40000, 2))
    disc = disc[np.linalg.norm(disc, axis=1) < 0.2]
    disc = disc[~((disc[:, 0] > 0.05) & (np.abs(disc[:, 1]) < 0.04))]
    plane = np.column_stack([disc, rng.normal(0, 0.001, len(disc))])
    obj = np.column_stack([rng.uniform(0.06, 0.19, 3000), rng.uniform(-0.03, 0.03, 3000), rng.uniform(0.01, 0.05, 3000)])
    keep, support = above_support(np.vstack([plane, obj]), 0)
    assert keep[len(plane):].mean() > 0.95 and keep[: len(plane)].mean() < 0.01
    assert support is not None and abs(float(support[1][2])) > 0.99


def test_objects_are_kept_on_the_viewpoints_side_of_the_support() -> None:
    from perception.support import above_support

    rng = np.random.default_rng(3)
    disc = rng.uniform(-0.2, 0.2, size=(30000, 2))
    disc = disc[np.linalg.norm(disc, axis=1) < 0.2]
    top = np.column_stack([disc, rng.normal(0, 0.001, len(disc))])
    ang = rng.uniform(0, 2 * np.pi, 2000)  # the turntable's rim, below its top: outnumbers...
    rim = np.column_stack([0.195 * np.cos(ang), 0.195 * np.sin(ang), rng.uniform(-0.03, -0.01, 2000)])
    screw = np.column_stack([rng.uniform(-0.01, 0.01, (300, 2)), rng.uniform(0.01, 0.05, 300)])  # ...a screw
    pts = np.vstack([top, rim, screw])
    keep, _ = above_support(pts, 0, viewpoint=np.array([0.0, -0.5, 0.6]))
    assert keep[-300:].all() and not keep[:-300].any()


def test_an_object_standing_out_past_the_supports_edge_stays_whole() -> None:
    from perception.support import above_support

    rng = np.random.default_rng(4)
    disc = rng.uniform(-0.2, 0.2, size=(30000, 2))
    disc = disc[np.linalg.norm(disc, axis=1) < 0.2]
    top = np.column_stack([disc, rng.normal(0, 0.001, len(disc))])
    # A handle from x = 0.15 to 0.25 m: its outer 5 cm stand out past the disc's rim...
    handle = np.column_stack([rng.uniform(0.15, 0.25, 3000), rng.uniform(-0.02, 0.02, 3000), rng.uniform(0.01, 0.03, 3000)])
    # ...and something beyond the rim, 5 cm from the handle, is not on the turntable.
    other = np.column_stack([rng.uniform(0.30, 0.33, 500), rng.uniform(-0.02, 0.02, 500), rng.uniform(0.01, 0.03, 500)])
    keep, _ = above_support(np.vstack([top, handle, other]), 0, viewpoint=np.array([0.0, -0.5, 0.6]))
    n = len(top)
    assert keep[n : n + 3000].all() and not keep[:n].any() and not keep[n + 3000 :].any()


def test_inside_columns_tells_overlapping_solids_from_neighbours() -> None:
    from perception.verification import inside_columns

    rng = np.random.default_rng(5)
    support = (np.zeros(3), np.array([0.0, 0.0, 1.0]))

    def box(x0: float, y0: float, size: float, h: float) -> np.ndarray:
        return np.column_stack([rng.uniform(x0, x0 + size, 2000), rng.uniform(y0, y0 + size, 2000), rng.uniform(0, h, 2000)])

    a = box(0.0, 0.0, 0.06, 0.04)
    assert inside_columns(box(0.03, 0.0, 0.06, 0.04), a, support, 0.004) > 0.4  # half inside
    assert inside_columns(box(0.07, 0.0, 0.06, 0.04), a, support, 0.004) == 0.0  # 1 cm beside it
    assert inside_columns(box(0.0, 0.0, 0.06, 0.04) + [0, 0, 0.06], a, support, 0.004) == 0.0  # on top


def test_look_alikes_beside_an_object_are_not_taken_for_it_or_the_board() -> None:
    from perception.reproduce import TABLE1

    # Full protocol trials (seed 0) missed by the recogniser of 17 Dec: 74 the saw's handle
    # stands out past the turntable's rim and was cut away with the desk; 71 a hammer fitted
    # loosely (4 mm RMS) over the saw's blue handle and a red block won over the saw (1.4 mm);
    # 272 a red block beside the drill was a board whose other half stood behind the drill;
    # 1058 a second board spanned a red block and the first board's end.
    specs = TABLE1.trials(False, 0)
    for i in (74, 71, 272, 1058):
        result = TABLE1.run(specs[i])
        assert result["correct"] and not result["false_positives"], result
        assert len(result["found"]) == len(set(result["found"])), result


@pytest.mark.slow
def test_more_look_alike_trials_of_the_full_protocol() -> None:
    from perception.reproduce import TABLE1

    # 5, 86: two red blocks in a row as a board (it fits them only loosely: their heights
    # differ); 290 a block beside the drill; 50 the hammer look-alike; 36 the saw end-on past
    # the rim; 667 a second wrench fitted on what the first left over.
    specs = TABLE1.trials(False, 0)
    for i in (5, 86, 290, 50, 36, 667):
        result = TABLE1.run(specs[i])
        assert result["correct"] and not result["false_positives"], result
        assert len(result["found"]) == len(set(result["found"])), result


def _desk_scene_detections(obj: str, seed: int) -> tuple[list[str], list[str]]:
    """(names of the scene's bodies found, names of false detections) in a desk scene where
    another part partly hides `obj` (perception.sim.scenes, 5-35 % hidden)."""
    from domains.catalogue import load_catalogue
    from perception.reproduce import _bodies_under, _false_detections, _templates
    from perception.sim.scenes import make_scene

    scene = make_scene(load_catalogue(), obj, "occlusion", seed=seed)
    dets = Recognizer(_templates(), seed=0).find(scene.cloud)
    under = _bodies_under(dets, scene.frame.cloud(), scene.frame.labels)
    names = [p.name for p in scene.objects]
    found = [names[b] for d, b in zip(dets, under, strict=True) if b >= 0 and names[b] == d.name]
    false = _false_detections([d.name for d in dets], under, names)
    return found, false


def test_a_part_touching_one_found_first_is_found_too() -> None:
    # A screw standing against the bolt (one cluster): the bolt was found, the screw's local
    # share counted the bolt's points against it (0.44 < 0.5) and it was lost.
    found, false = _desk_scene_detections("screw", 0)
    assert sorted(found) == ["bolt", "screw"] and not false


@pytest.mark.slow
def test_touching_parts_and_no_part_on_another_objects_leftovers() -> None:
    found, false = _desk_scene_detections("bolt", 2)  # a bolt against a screw
    assert sorted(found) == ["bolt", "screw"] and not false
    # What a saw's / wood planer's template view does not cover stays no screw / nut of its
    # own (with the touching rule alone, a screw at 0.49 and a nut at 0.57 coverage were).
    for obj in ("saw", "wood-planer"):
        found, false = _desk_scene_detections(obj, 2)
        assert obj in found and not false, (obj, found, false)
