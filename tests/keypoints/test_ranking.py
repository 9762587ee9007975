"""People ranking: the subject first, decoys mostly outside the frame and duplicates left out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from smplify.keypoints import Keypoints2D, get_layout
from smplify.keypoints.ranking import RankingConfig, is_duplicate, person_score, rank_people

W, H = 640, 480
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def _person(x0, y0, x1, y1, conf=0.9, seed=0) -> Keypoints2D:
    """A COCO-17 person whose keypoints fill the box (x0, y0, x1, y1)."""
    rng = np.random.default_rng(seed)
    n = len(get_layout("coco17"))
    u = np.linspace(0.1, 0.9, n)
    xy = np.c_[x0 + (x1 - x0) * rng.uniform(0.1, 0.9, n), y0 + (y1 - y0) * u]
    xy[0], xy[-1] = (x0, y0), (x1, y1)
    return Keypoints2D("coco17", xy, np.full(n, conf), score=0.95)


def test_a_decoy_mostly_outside_the_frame_is_left_out_and_the_subject_comes_first():
    subject = _person(250, 100, 390, 460)
    decoy = _person(-700, 170, 710, 500, conf=0.96, seed=1)  # the largest box, mostly beyond the left edge
    ranked = rank_people([decoy, subject], W, H)
    assert ranked.people == [subject]
    assert len(ranked.dropped) == 1 and ranked.dropped[0][0] is decoy
    assert "outside the image" in ranked.dropped[0][1]


def test_the_largest_confident_person_inside_leads():
    small, big = _person(20, 200, 80, 320), _person(300, 60, 460, 470, conf=0.8)
    ranked = rank_people([small, big], W, H)
    assert ranked.people == [big, small] and ranked.scores[0] > ranked.scores[1]


def test_a_duplicate_detection_inside_a_better_one_is_removed():
    subject = _person(250, 100, 390, 460)
    shifted = Keypoints2D("coco17", subject.xy + 4.0, subject.conf * 0.9,
                          bbox=np.array([262, 140, 380, 440], np.float32))
    other = _person(400, 100, 520, 460, seed=3)  # a real neighbour, overlapping but elsewhere
    assert is_duplicate(shifted, subject) and not is_duplicate(other, subject)
    ranked = rank_people([shifted, other, subject], W, H)
    assert ranked.people[0] is subject and shifted not in ranked.people and other in ranked.people
    assert [why for _, why in ranked.dropped] == ["a duplicate of a better-scored person"]


def test_few_confident_landmarks_and_max_people():
    faint = Keypoints2D("coco17", _person(20, 20, 200, 400).xy, np.r_[np.full(4, 0.9), np.full(13, 0.2)])
    people = [_person(300, 60, 460, 470), _person(20, 200, 80, 320, seed=2), faint]
    ranked = rank_people(people, W, H, RankingConfig(max_people=1))
    assert ranked.people == [people[0]]
    reasons = sorted(why for _, why in ranked.dropped)
    assert reasons[0].startswith("beyond --max-people 1") and "too few confident keypoints" in reasons[1]


def test_score_is_confidence_times_inside_times_prominence():
    p = _person(0, 0, 320, 240)
    score, inside = person_score(p, W, H)
    assert inside == 1.0 and score == pytest.approx(0.9 * 1.0 * 0.25, rel=1e-5)
    half = Keypoints2D("coco17", p.xy - [160, 0], p.conf)
    assert person_score(half, W, H)[1] < 1.0


@pytest.mark.skipif(not (SHARED / "h36m").is_dir(), reason="needs ../shared (Human3.6M, COCO, MPII)")
def test_the_annotated_subject_is_first_on_the_shared_photos():
    from smplify.detectors.base import read_image
    from smplify.detectors.registry import create_detector

    det = create_detector("blazepose")
    for path, joints in _annotated_subjects().items():
        img = read_image(path)
        ranked = rank_people(det.detect(img, image_path=str(path)), img.shape[1], img.shape[0])
        assert ranked.people, path
        gt = np.r_[joints.min(0), joints.max(0)]
        ious = [_iou(gt, p.visible_box(0.3)) for p in ranked.people]
        assert int(np.argmax(ious)) == 0, f"{path}: the annotated subject is not people[0] ({ious})"


def _annotated_subjects() -> dict[Path, np.ndarray]:
    """Image -> the 2D joints of its largest annotated person (by box)."""
    out = {}
    z = np.load(SHARED / "h36m" / "test_h36m_body3d.npz")
    for name, part in zip(z["imgname"], z["part"]):
        out[SHARED / "h36m" / str(name)] = part[part[:, 2] > 0, :2]
    for e in json.loads((SHARED / "images" / "mpii" / "test_mpii.json").read_text()):
        out[SHARED / "images" / "mpii" / e["image"]] = np.array(e["joints"])[np.array(e["joints_vis"]) > 0]
    coco = json.loads((SHARED / "images" / "coco" / "test_coco.json").read_text())
    names = {i["id"]: i["file_name"] for i in coco["images"]}
    best: dict[int, dict] = {}
    for a in coco["annotations"]:
        if a["image_id"] not in best or a["bbox"][2] * a["bbox"][3] > best[a["image_id"]]["bbox"][2] * best[a["image_id"]]["bbox"][3]:
            best[a["image_id"]] = a
    for iid, a in best.items():
        k = np.array(a["keypoints"], float).reshape(-1, 3)
        out[SHARED / "images" / "coco" / names[iid]] = k[k[:, 2] > 0, :2]
    return out


def _iou(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - iw * ih
    return float(iw * ih / max(union, 1e-6))


def test_a_face_or_hands_not_found_do_not_make_the_body_faint():
    """BlazePose with hands and face gives 543 points; a face it did not find (a person seen from
    behind) leaves 468 of them at confidence 0. The body's points decide the confidence."""
    names = get_layout("blazepose33_hands_face468").joints
    body = _person(100, 40, 300, 460)
    xy = np.zeros((len(names), 2))
    xy[:17] = body.xy
    xy[17:] = body.xy.mean(0)
    conf = np.zeros(len(names))
    conf[:33] = 0.9
    p = Keypoints2D("blazepose33_hands_face468", xy, conf, score=0.95)
    ranked = rank_people([p], W, H)
    assert ranked.people == [p]
    assert person_score(p, W, H)[0] == pytest.approx(person_score(body, W, H)[0], rel=1e-5)
