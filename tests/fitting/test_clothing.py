"""The clothing layer on a rendered anny body, its mask grown like clothes: the clothed
silhouette grows into the wider mask while the body stays put, the rest-pose offsets re-pose
to the clothed mesh, the Laplacian keeps the layer smooth, the hands and face stay near the
body, and people without a usable mask get no layer."""

import dataclasses

import cv2
import numpy as np
import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.fitting import clothing
from smplify.fitting.offset_terms import laplacian_energy, sparse_product, uniform_laplacian
from smplify.fitting.silhouette_rows import SilhouetteTarget
from smplify.keypoints import Keypoints2D, PersonMask

CAM = Camera(900.0, 900.0, 320.0, 320.0, 640, 640)


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


def _params(body):
    p = body.zero_params(1)
    p["transl"] = torch.tensor([[0.0, 0.0, 3.0]])
    p["global_orient"] = torch.tensor([[np.pi, 0.0, 0.0]])
    return p


def _silhouette(body, vertices: torch.Tensor) -> np.ndarray:
    from smplify.render.software_renderer import rasterize

    uv = project_points(vertices, CAM.K_tensor()).double().numpy()
    frag = rasterize(uv, vertices[:, 2].double().numpy(), body.faces.numpy(), CAM.width, CAM.height)
    sil = np.zeros((CAM.height, CAM.width), bool)
    sil[frag.ys, frag.xs] = True
    return sil


@pytest.fixture(scope="module")
def scene(body):
    """The body's params, its silhouette, a mask 6 px wider all round (clothes), its keypoints."""
    p = _params(body)
    with torch.no_grad():
        out = body(**p, vertices=True, layout="coco17")
    sil = _silhouette(body, out.vertices[0])
    wide = cv2.dilate(sil.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (13, 13))) > 0
    kp = project_points(out.keypoints[0], CAM.K_tensor()).numpy()
    person = Keypoints2D("coco17", kp, np.ones(len(kp), np.float32)).with_mask(PersonMask.from_full(wide))
    return p, sil, wide, person


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


@pytest.fixture(scope="module")
def layer(body, scene):
    p, _, wide, person = scene
    params = {k: v[0].numpy() for k, v in p.items()}
    return clothing.fit_clothing(body, params, CAM.K_tensor().numpy(), SilhouetteTarget(person.mask), person)


def test_the_clothed_silhouette_grows_into_a_wider_mask(body, scene, layer):
    _, sil, wide, _ = scene
    clothed = _silhouette(body, torch.as_tensor(layer.vertices))
    assert _iou(clothed, wide) > _iou(sil, wide) + 0.05
    assert np.percentile(layer.normal_offsets, 95) > 0.005   # the outline moves out (6 px: about 2 cm)


def test_the_rest_offsets_repose_to_the_clothed_mesh(body, scene, layer):
    p = scene[0]
    again = clothing.clothed_vertices(body, p, torch.as_tensor(layer.offsets))
    assert torch.allclose(again, torch.as_tensor(layer.vertices), atol=1e-4)


def test_hands_and_face_are_held_near_the_body(body, layer):
    held = clothing.held_weights(body) > 1
    assert 1000 < int(held.sum()) < body.num_vertices // 2
    d = np.abs(layer.normal_offsets)
    assert d[held.numpy()].mean() < 0.5 * d[~held.numpy()].mean()


def test_the_laplacian_keeps_the_layer_smooth(body, scene, layer, monkeypatch):
    p, _, _, person = scene
    params = {k: v[0].numpy() for k, v in p.items()}
    monkeypatch.setattr(clothing, "SMOOTH_STEPS", 0)
    rough = clothing.fit_clothing(body, params, CAM.K_tensor().numpy(), SilhouetteTarget(person.mask), person,
                                  weights={"laplacian": 0.0})
    L = uniform_laplacian(body.faces.numpy(), body.num_vertices)

    def roughness(c):
        D = torch.as_tensor(c.offsets)[None]
        return float(laplacian_energy(D, L)) / max(float((D * D).sum(-1).mean()) * 1e4, 1e-9)

    assert roughness(layer) < 0.5 * roughness(rough)


def test_the_sparse_product_has_the_dense_gradient(body):
    f = body.faces.numpy()[:200]
    L = uniform_laplacian(f, int(f.max()) + 1)
    x = torch.randn(L.shape[0], 2, requires_grad=True)
    (sparse_product(L, x) ** 2).sum().backward()
    xd = x.detach().clone().requires_grad_(True)
    ((torch.as_tensor(L.toarray()) @ xd) ** 2).sum().backward()
    assert torch.allclose(x.grad, xd.grad, atol=1e-5)


def test_people_without_a_usable_mask_get_no_layer(body, scene):
    from smplify.fitting.result import FitQuality, FitResult, PersonFit

    p, _, _, person = scene
    q = FitQuality(energy=0.0, reproj_median_px=0.0, reproj_median_frac=0.0, num_keypoints=17)
    fit = {k: v[0].numpy() for k, v in p.items()}
    bare = dataclasses.replace(person, mask=None)
    people = [PersonFit(ok=True, keypoints2d=bare, quality=q, **fit), PersonFit(ok=False, keypoints2d=person, quality=q)]
    res = FitResult(camera=CAM, body_model="anny", joint_names=body.joint_names, shape_names=body.shape_names,
                    layout="coco17", people=people)
    assert clothing.clothe_people(body, res) == [None, None]
