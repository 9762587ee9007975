"""The clothing layer's files: a clothed PLY that opens in trimesh with the body's topology,
rest-pose offsets that re-pose to it, the clothed overlay when asked, and nothing for a person
without a mask."""

import dataclasses

import numpy as np
import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.io.options import OutputOptions

CAM = Camera(900.0, 900.0, 320.0, 320.0, 640, 640)


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


def _result(body, with_mask: bool):
    import cv2

    from smplify.fitting.result import FitQuality, FitResult, PersonFit
    from smplify.keypoints import Keypoints2D, PersonMask
    from smplify.render.software_renderer import rasterize

    p = body.zero_params(1)
    p["transl"] = torch.tensor([[0.0, 0.0, 3.0]])
    p["global_orient"] = torch.tensor([[np.pi, 0.0, 0.0]])
    with torch.no_grad():
        out = body(**p, vertices=True, layout="coco17")
    uv = project_points(out.vertices[0], CAM.K_tensor()).double().numpy()
    frag = rasterize(uv, out.vertices[0, :, 2].double().numpy(), body.faces.numpy(), CAM.width, CAM.height)
    sil = np.zeros((CAM.height, CAM.width), np.uint8)
    sil[frag.ys, frag.xs] = 1
    wide = cv2.dilate(sil, np.ones((11, 11), np.uint8)) > 0
    kp = project_points(out.keypoints[0], CAM.K_tensor()).numpy()
    person = Keypoints2D("coco17", kp, np.ones(len(kp), np.float32))
    if with_mask:
        person = person.with_mask(PersonMask.from_full(wide))
    q = FitQuality(energy=0.0, reproj_median_px=0.0, reproj_median_frac=0.0, num_keypoints=17)
    fit = PersonFit(ok=True, keypoints2d=person, quality=q, **{k: v[0].numpy() for k, v in p.items()})
    return FitResult(camera=CAM, body_model="anny", joint_names=body.joint_names, shape_names=body.shape_names,
                     layout="coco17", people=(fit,)), p


def test_the_clothed_files_open_and_repose(body, tmp_path):
    import trimesh

    from smplify.io.clothing_outputs import write_clothing_outputs

    result, p = _result(body, True)
    img = np.full((CAM.height, CAM.width, 3), 200, np.uint8)
    paths = write_clothing_outputs(result, img, tmp_path, body, OutputOptions(views=("overlay", "side")))
    assert set(paths) == {"person_0_clothed.ply", "person_0_clothing.npz", "overlay_clothed.png", "side_clothed.png"}
    mesh = trimesh.load(paths["person_0_clothed.ply"], process=False)
    assert mesh.vertices.shape == (body.num_vertices, 3) and len(mesh.faces) == len(body.faces)
    offsets = np.load(paths["person_0_clothing.npz"])["offsets"]
    with torch.no_grad():
        bare = body(**p, vertices=True).vertices[0].numpy()
        dressed = body(**p, vertices=True, rest_offsets=torch.as_tensor(offsets)[None]).vertices[0].numpy()
    assert np.abs(dressed - mesh.vertices).max() < 1e-4     # camera frame, as person_0.ply
    assert np.abs(dressed - bare).max() > 0.005             # the layer moved something


def test_a_person_without_a_mask_gets_no_files(body, tmp_path):
    from smplify.io.clothing_outputs import write_clothing_outputs

    result, _ = _result(body, False)
    assert write_clothing_outputs(result, None, tmp_path, body, OutputOptions()) == {}
    assert not any(tmp_path.iterdir())
