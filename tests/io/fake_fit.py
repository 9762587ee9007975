"""A tiny deterministic body model and FitResults built on it, for the io/render tests."""

from __future__ import annotations

import numpy as np
import torch
import trimesh
from kornia.geometry.conversions import axis_angle_to_rotation_matrix

from smplify.body.base import BodyModel, BodyOutput
from smplify.camera import Camera, project_points
from smplify.fitting.result import FitQuality, FitResult, PersonFit
from smplify.keypoints import Keypoints2D, get_layout


class BlobBody(BodyModel):
    """A 'body' that is an ellipsoid: shape scales it, pose[0] bends its upper half."""

    def __init__(self) -> None:
        super().__init__()
        s = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        self.name = "blob"
        self.joint_names = ("root", "mid", "top")
        self.parents = np.array([-1, 0, 1])
        self.shape_names = ("width", "height")
        self.shape_low = torch.tensor([0.1, 0.5])
        self.shape_high = torch.tensor([1.0, 2.5])
        self.shape_default = torch.tensor([0.3, 1.7])
        self.register_buffer("rest", torch.tensor(s.vertices, dtype=torch.float32))
        self.faces = torch.tensor(s.faces, dtype=torch.int64)
        self.layouts = ("coco17",)
        self.part_names = ("lower", "upper")
        self.vertex_part = (self.rest[:, 1] > 0).long()

    def forward(self, pose, shape, global_orient, transl, *, layout=None, vertices=False):
        B = pose.shape[0]
        v = self.rest[None].expand(B, -1, -1) * torch.stack(
            [shape[:, 0], 0.5 * shape[:, 1], shape[:, 0] * 0.6], -1)[:, None]
        bend = axis_angle_to_rotation_matrix(pose[:, 0])
        upper = (v[..., 1:2] > 0).float()
        v = upper * (v @ bend.transpose(1, 2)) + (1 - upper) * v
        R = axis_angle_to_rotation_matrix(global_orient)
        v = v @ R.transpose(1, 2) + transl[:, None]
        joints = torch.stack([v.mean(1), v[:, :10].mean(1), v[:, -10:].mean(1)], 1)
        kp = None
        valid = None
        if layout is not None:
            K = len(get_layout(layout))
            kp = v[:, torch.linspace(0, v.shape[1] - 1, K).long()]
            valid = torch.ones(K, dtype=torch.bool)
        return BodyOutput(joints, kp, v if vertices else None, layout, valid)


def blob_result(body: BodyModel, n_people: int = 2, unfitted: int = 0, cam: Camera | None = None,
                seed: int = 0, track_ids: bool = False) -> FitResult:
    """``n_people`` fitted blobs side by side ~3 m away, plus ``unfitted`` people with ok=False."""
    cam = cam or Camera.from_fov(320, 240)
    g = torch.Generator().manual_seed(seed)
    lay = get_layout("coco17")
    people = []
    for i in range(n_people):
        pose = (0.3 * torch.randn(1, body.num_pose_joints, 3, generator=g))
        shape = body.shape_default[None].clone()
        orient = torch.tensor([[np.pi + 0.1 * i, 0.2 * i, 0.0]])
        transl = torch.tensor([[-0.6 + 1.2 * i, 0.1, 3.0 + 0.5 * i]])
        out = body(pose, shape, orient, transl, layout="coco17")
        kp3 = out.keypoints[0]
        kp2 = project_points(kp3, cam.K_tensor())
        det = Keypoints2D("coco17", (kp2 + 2.0 * torch.randn(kp2.shape, generator=g)).numpy(),
                          np.full(len(lay), 0.9, np.float32))
        people.append(PersonFit(
            True, det, FitQuality(1.0, 2.5 + i, 0.01, len(lay), lay.joints, ()),
            pose=pose[0].numpy(), shape=shape[0].numpy(), global_orient=orient[0].numpy(),
            transl=transl[0].numpy(), keypoints3d=kp3.detach().numpy(),
            keypoints3d_valid=np.ones(len(lay), bool), keypoints3d_coco17=kp3.detach().numpy(),
            keypoints2d_fit=kp2.detach().numpy(), track_id=(10 + i) if track_ids else None))
    for j in range(unfitted):
        det = Keypoints2D("coco17", np.full((len(lay), 2), 50.0 + j, np.float32), np.zeros(len(lay), np.float32),
                          bbox=np.array([10, 10, 60, 120], np.float32))
        people.append(PersonFit(False, det, FitQuality(float("nan"), float("nan"), float("nan"), 0, (),
                                                       ("not enough keypoints",))))
    return FitResult(cam, "blob", body.joint_names, body.shape_names, "coco17", tuple(people),
                     image_path="/nowhere/photo.jpg")
