"""Person masks and BlazePose's 3D points on renders of the anny body, where the truth is known.

A turned body alone, and two bodies one in front of the other, rendered with the software
renderer on a grey background; the detector's masks are compared with the rendered (visible)
silhouettes, its world landmarks with the body's own keypoints in camera coordinates.
"""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import roma  # noqa: E402

from smplify.camera import Camera  # noqa: E402
from smplify.detectors.blazepose import BlazePoseDetector  # noqa: E402
from smplify.keypoints import Keypoints3D  # noqa: E402
from smplify.render.scene import RenderScene, SceneMesh  # noqa: E402
from smplify.render.software_renderer import SoftwareRenderer  # noqa: E402

CAM = Camera.from_fov(480, 640)
BONES = [("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"), ("right_shoulder", "right_elbow"),
         ("right_elbow", "right_wrist"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
         ("right_hip", "right_knee"), ("right_knee", "right_ankle"), ("left_shoulder", "right_shoulder"),
         ("left_hip", "right_hip")]


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    try:
        return load_body_model("anny")
    except Exception as e:  # noqa: BLE001 - anny's data is built at install; without it, nothing to render
        pytest.skip(f"anny body model unavailable: {e}")


def _posed(body, yaw: float, transl):
    p = body.zero_params(1)
    rot = roma.rotvec_to_rotmat(torch.tensor([[np.pi, 0.0, 0.0]])) @ roma.rotvec_to_rotmat(
        torch.tensor([[0.0, yaw, 0.0]]))
    p["global_orient"] = roma.rotmat_to_rotvec(rot)
    p["transl"] = torch.tensor([transl], dtype=torch.float32)
    with torch.no_grad():
        out = body(**p, vertices=True, layout="coco17")
    return out.vertices[0].numpy(), out.keypoints[0].numpy()


def _render(body, people):
    """``(BGR image, render output with labels, [coco17 keypoints (17, 3) camera metres])``."""
    meshes, kps = [], []
    for (yaw, transl), colour in zip(people, [(0.8, 0.55, 0.45), (0.45, 0.6, 0.8)]):
        v, kp = _posed(body, yaw, transl)
        meshes.append(SceneMesh(v, body.faces.numpy(), colour))
        kps.append(kp)
    out = SoftwareRenderer().render(RenderScene(tuple(meshes), CAM), labels=True)
    img = np.full((640, 480, 3), 0.55, np.float32) * (1 - out.coverage[..., None]) + out.color
    bgr = np.ascontiguousarray((np.clip(img, 0, 1) * 255).astype(np.uint8)[..., ::-1])
    return bgr, out, kps


@pytest.fixture(scope="module")
def one_turned(body):
    return _render(body, [(0.6, (0.0, 0.1, 3.2))])


@pytest.fixture(scope="module")
def two_people(body):
    return _render(body, [(0.0, (-0.35, 0.1, 3.0)), (0.3, (0.35, 0.1, 4.0))])


@pytest.mark.slow
@pytest.mark.parametrize("source", ["roi", "roi+selfie"])
def test_mask_matches_the_rendered_silhouette(one_turned, source):
    bgr, out, _ = one_turned
    people = BlazePoseDetector(max_people=1, masks=source).detect(bgr)
    assert len(people) == 1
    mask = people[0].mask
    assert mask is not None and mask.image_size == bgr.shape[:2]
    assert mask.iou(out.mask) > 0.9


@pytest.mark.slow
def test_no_mask_unless_asked(one_turned):
    people = BlazePoseDetector(max_people=1).detect(one_turned[0])
    assert people[0].mask is None


@pytest.mark.slow
def test_masks_of_two_people_follow_occlusion(two_people):
    """The person behind gets only their visible pixels; each mask overlaps its own person most."""
    bgr, out, kps = two_people
    people = BlazePoseDetector(masks="roi").detect(bgr)
    assert len(people) == 2
    # match detections to rendered people by the nose's image position
    truth = [out.labels == i for i in range(2)]
    for p in people:
        ious = [p.mask.iou(t) for t in truth]
        assert max(ious) > 0.8, ious
        assert min(ious) < 0.1, ious
    a, b = (p.mask.binary() for p in people)
    assert (a & b).sum() == 0  # one owner per pixel


@pytest.mark.slow
def test_world_landmarks_are_in_the_cameras_axes(one_turned):
    """Bone directions within ~25 degrees of the truth, the nearer shoulder nearer, lengths metric."""
    bgr, _, kps = one_turned
    p3 = BlazePoseDetector(max_people=1).detect(bgr)[0].points3d
    assert p3.frame == "camera_axes" and p3.source == "blazepose_world"
    got, _ = p3.to_layout("coco17").bone_vectors(BONES)
    want, _ = Keypoints3D("coco17", kps[0], np.ones(17), frame="camera").bone_vectors(BONES)
    cos = (got * want).sum(1) / np.linalg.norm(got, axis=1) / np.linalg.norm(want, axis=1)
    angles = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    assert np.median(angles) < 15 and angles.max() < 40, angles.round()
    ratio = np.linalg.norm(got, axis=1) / np.linalg.norm(want, axis=1)
    assert 0.75 < np.median(ratio) < 1.3
    shoulders = BONES.index(("left_shoulder", "right_shoulder"))
    assert np.sign(got[shoulders, 2]) == np.sign(want[shoulders, 2])  # depth order of the shoulders
    assert np.sign(got[shoulders, 0]) == np.sign(want[shoulders, 0])  # left/right


@pytest.mark.slow
def test_world_landmarks_turn_with_the_image(one_turned):
    """On the image turned 90 degrees the ROI turns, and the 3D points turn with the image."""
    bgr = one_turned[0]
    det = BlazePoseDetector(max_people=1)
    up = det.detect(bgr)[0].points3d
    side = det.detect(np.ascontiguousarray(np.rot90(bgr, k=-1)))[0].points3d  # clockwise
    a, _ = up.bone_vectors(BONES)
    b, _ = side.bone_vectors(BONES)
    turned = np.stack([-a[:, 1], a[:, 0], a[:, 2]], axis=1)  # x' = -y, y' = x for a clockwise turn
    cos = (turned * b).sum(1) / np.linalg.norm(turned, axis=1) / np.linalg.norm(b, axis=1)
    assert np.median(np.degrees(np.arccos(np.clip(cos, -1, 1)))) < 15


@pytest.mark.slow
def test_hands_found_and_carried_in_3d_at_the_wrists(one_turned):
    from smplify.keypoints import get_layout

    p = BlazePoseDetector(max_people=1, hands=True).detect(one_turned[0])[0]
    lay = get_layout(p.layout)
    for side in ("left", "right"):
        i = lay.index(f"{side}_hand_root")
        assert p.conf[i] > 0.5, side
        np.testing.assert_allclose(p.points3d.xyz[i], p.points3d.xyz[lay.index(f"{side}_wrist")], atol=1e-6)
        span = np.ptp(p.points3d.xyz[i:i + 21], axis=0).max()  # metres: a hand, not a body
        assert 0.05 < span < 0.3, span
        assert np.linalg.norm(p.xy[i] - p.xy[lay.index(f"{side}_wrist")]) < 15  # pixels
