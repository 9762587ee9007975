"""Several images fitted as one batch equal the image-by-image fits to rounding."""


import numpy as np
import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.fitting.fitter import fit_images, fit_people
from smplify.fitting.init import yaw_rotvec
from smplify.keypoints import Keypoints2D


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


def _image(body, seed: int, fov: float, n_people: int):
    g = torch.Generator().manual_seed(seed)
    cam = Camera.from_fov(640 + 64 * seed, 900, fov)
    people = []
    for k in range(n_people):
        pose = torch.randn(1, body.num_pose_joints, 3, generator=g) * 0.1
        go = yaw_rotvec(torch.tensor([0.5 * seed + k]))
        tr = torch.tensor([[0.8 * k - 0.4, 0.1, 4.0 + seed]])
        with torch.no_grad():
            out = body(pose, body.shape_default[None].clone(), go, tr, layout="coco17_feet")
        xy = project_points(out.keypoints, cam.K_tensor())[0].numpy()
        people.append(Keypoints2D("coco17_feet", xy, np.ones(len(xy), np.float32)))
    return people, cam


def test_batched_images_equal_one_by_one(body):
    items = [(*_image(body, s, fov, n), f"img{s}.jpg") for s, fov, n in ((0, 55.0, 1), (1, 70.0, 2), (2, 40.0, 1))]
    batched = fit_images(body, items)
    assert [r.image_path for r in batched] == ["img0.jpg", "img1.jpg", "img2.jpg"]
    for (people, cam, path), res in zip(items, batched):
        one = fit_people(body, people, cam, image_path=path)
        assert res.camera == cam and len(res.people) == len(people)
        for a, b in zip(res.people, one.people):
            assert a.ok and b.ok
            # batched matrix products round differently, and L-BFGS's stopping tests amplify that
            # to about 1 % of the energy and a centimetre (a wrong camera moves metres)
            np.testing.assert_allclose(a.keypoints3d, b.keypoints3d, atol=0.025)
            assert abs(a.quality.reproj_median_px - b.quality.reproj_median_px) < 0.3
