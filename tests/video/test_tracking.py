"""Tracker: IDs stay with people through order changes, crossings and short occlusions."""

from __future__ import annotations

import json

import numpy as np

from smplify.keypoints import Keypoints2D
from smplify.video.tracking import Tracker, TrackerConfig, box_iou, keypoint_similarity


def person(cx: float, cy: float = 200.0, h: float = 160.0) -> Keypoints2D:
    rng = np.random.default_rng(int(cx * 10))
    template = rng.uniform(-0.5, 0.5, (17, 2)) * np.array([h * 0.4, h])
    return Keypoints2D("coco17", template + [cx, cy], np.full(17, 0.9, np.float32))


def test_box_iou_and_similarity():
    a = np.array([[0, 0, 10, 10]], float)
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 30]], float)
    np.testing.assert_allclose(box_iou(a, b), [[50 / 150, 0.0]])
    p = person(100)
    assert keypoint_similarity(p.xy, p.conf, p.xy, p.conf, 100) == 1.0
    assert keypoint_similarity(p.xy, p.conf, p.xy + 50, p.conf, 100) < 0.01


def test_ids_follow_people_not_list_order():
    tr = Tracker()
    for step in range(10):
        a, b = person(100 + 5 * step), person(400 - 5 * step)
        people = [a, b] if step % 2 == 0 else [b, a]  # the detector's order flips every frame
        out = tr.update(people, step)
        id_a = [p.track_id for p in out if p.xy is not None and np.allclose(p.xy, a.xy)]
        id_b = [p.track_id for p in out if np.allclose(p.xy, b.xy)]
        assert (id_a, id_b) == ([0], [1])


def test_short_occlusion_keeps_the_id_and_new_people_get_new_ids():
    tr = Tracker(TrackerConfig(max_age=10))
    seen = []
    for step in range(20):
        people = [person(100 + 8 * step)]
        if 6 <= step < 11:  # occluded for 5 frames: not detected
            people = []
        if step == 15:
            people.append(person(500))
        out = tr.update(people, step)
        seen.append([p.track_id for p in out])
    moving = [s[0] for s in seen if s]
    assert set(moving) == {0}, seen
    assert seen[15] == [0, 1]


def test_lost_for_too_long_gets_a_new_id_and_state_round_trips():
    tr = Tracker(TrackerConfig(max_age=3))
    tr.update([person(100)], 0)
    state = json.loads(json.dumps(tr.state_dict()))
    tr2 = Tracker(TrackerConfig(max_age=3))
    tr2.load_state_dict(state)
    assert tr2.update([person(102)], 1)[0].track_id == 0
    assert tr2.update([person(104)], 10)[0].track_id == 1


def _inside(p: Keypoints2D) -> Keypoints2D:
    """A partial duplicate of ``p``: its lower body found again, a little off, inside ``p``'s box."""
    conf = np.where(np.arange(17) >= 11, 0.8, 0.0).astype(np.float32)
    return Keypoints2D("coco17", 0.9 * p.xy + 0.1 * p.xy.mean(0), conf)


def test_a_duplicated_detection_makes_no_track():
    tr = Tracker()
    ids = set()
    for step in range(12):
        subject = person(100 + 4 * step)
        people = [subject, _inside(subject)] if step >= 2 else [subject]
        ids |= {p.track_id for p in tr.update(people, step)}
    assert ids == {0}


def test_a_window_leaves_out_a_flickering_detection_and_numbers_real_tracks_in_order():
    tr = Tracker()
    frames = []
    for step in range(20):
        people = [person(100 + 2 * step)]
        if step in (2, 3, 4, 15):
            people.append(person(600, cy=400, h=60))  # a false detection in 4 frames
        if step >= 8:
            people.append(person(350))  # a real person from frame 8 on
        frames.append(people)
    out = tr.track_window(frames, list(range(20)))
    assert {p.track_id for fr in out for p in fr} == {0, 1}
    assert [p.track_id for p in out[10]] == [0, 1] and len(out[3]) == 1


def test_someone_walking_in_behind_gets_an_id_once_apart():
    tr = Tracker()
    seen = []
    for step in range(12):
        front = person(300)
        behind = [] if step < 3 else [_inside(front)] if step < 6 else [person(300 + 40 * (step - 5))]
        seen.append([p.track_id for p in tr.update([front, *behind], step)])
    assert seen[:6] == [[0]] * 6 and all(s == [0, 1] for s in seen[7:]), seen
