"""The clothing layer's files: a clothed mesh in each ``--mesh-format`` that opens in trimesh with
the body's topology, rest-pose offsets that re-pose to it (and always written), the clothed overlay
when asked, nothing for a person without a mask, and ``load_result`` reading the layers back."""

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
    paths = write_clothing_outputs(result, img, tmp_path, body, OutputOptions(views=("overlay", "side"),
                                                                              mesh_formats=("ply",)))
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


@pytest.fixture(scope="module")
def dressed(body):
    """The masked result with its people's layers fitted once (``with_clothing``)."""
    from smplify.fitting.clothing import with_clothing

    result, p = _result(body, True)
    with torch.no_grad():
        kp3 = body(**p, layout="coco17").keypoints[0]
    uv = project_points(kp3, CAM.K_tensor()).numpy()
    kp3 = kp3.numpy()
    person = dataclasses.replace(result.people[0], keypoints3d=kp3, keypoints3d_valid=np.ones(len(kp3), bool),
                                 keypoints3d_coco17=kp3, keypoints2d_fit=uv)  # a writable result.json
    return with_clothing(body, dataclasses.replace(result, people=(person,)))


@pytest.mark.parametrize("formats", [("obj", "glb"), ("glb",), ()])
def test_the_clothed_mesh_follows_the_mesh_formats(body, dressed, tmp_path, formats):
    import trimesh

    from smplify.io.clothing_outputs import write_clothing_outputs

    paths = write_clothing_outputs(dressed, None, tmp_path, body, OutputOptions(views=(), mesh_formats=formats))
    assert set(paths) == {f"person_0_clothed.{f}" for f in formats} | {"person_0_clothing.npz"}
    layer = dressed.people[0].clothing
    for f in formats:
        mesh = trimesh.load(paths[f"person_0_clothed.{f}"], process=False, force="mesh")
        assert mesh.vertices.shape == (body.num_vertices, 3) and len(mesh.faces) == len(body.faces)
        if f == "obj":  # camera frame as the body's OBJ (GLB is glTF's y-up)
            assert np.abs(mesh.vertices - layer.vertices).max() < 1e-5


def test_load_result_reads_the_layers_back(body, dressed, tmp_path):
    from smplify.errors import InputFileError
    from smplify.io import load_result
    from smplify.io.clothing_outputs import write_clothing_outputs
    from smplify.io.outputs import write_fit_outputs

    write_fit_outputs(dressed, None, tmp_path, body=body, options=OutputOptions(views=(), mesh_formats=()))
    bare, _ = load_result(tmp_path, body=body)
    assert bare.people[0].clothing is None           # no layer written, none read
    write_clothing_outputs(dressed, None, tmp_path, body, OutputOptions(views=(), mesh_formats=()))
    back, verts = load_result(tmp_path, body=body)
    layer, got = dressed.people[0].clothing, back.people[0].clothing
    assert np.array_equal(got.offsets, layer.offsets) and np.array_equal(got.normal_offsets, layer.normal_offsets)
    assert np.abs(got.vertices - layer.vertices).max() < 1e-4
    assert np.abs(got.vertices - verts[0]).max() > 0.005   # the clothed mesh, not the body's
    light, none = load_result(tmp_path, vertices=False)
    assert none is None and light.people[0].clothing.vertices is None
    assert np.array_equal(light.people[0].clothing.offsets, layer.offsets)
    (tmp_path / "person_0_clothing.npz").write_bytes(b"not an npz")
    with pytest.raises(InputFileError, match="person_0_clothing.npz"):
        load_result(tmp_path, body=body)
