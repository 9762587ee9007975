"""The body-model interface every adapter implements (anny, SMPL, SMPL+H, SMPL-X).

Model frame (the frame of a body with ``global_orient = 0`` and ``transl = 0``), shared by all
adapters so that the fitter, the priors and the renderer never special-case a model:
``+y`` up, ``+z`` the direction the body faces, ``+x`` the body's own left, metres; the root
joint (the pelvis) sits at the origin of the rest pose for the default shape, up to a few cm.
The posed body in camera coordinates (OpenCV: x right, y down, z forward) is
``R(global_orient) @ (X - root_rest) + root_rest + transl``, i.e. ``global_orient`` rotates about
the rest root joint, so translation and orientation stay decoupled for the optimiser.
"""

from __future__ import annotations

import abc
import dataclasses

import numpy as np
import torch

__all__ = ["BodyModel", "BodyOutput"]


@dataclasses.dataclass(frozen=True)
class BodyOutput:
    """Geometry of a batch of posed bodies.

    Attributes:
        joints: ``(B, J, 3)`` joint (bone head) positions, metres, in the output frame.
        keypoints: ``(B, K, 3)`` keypoints of ``layout``, metres, or ``None`` if no layout was asked.
        vertices: ``(B, V, 3)`` mesh vertices, metres, or ``None`` unless ``vertices=True``.
        layout: the layout name of ``keypoints``, or ``None``.
        keypoint_valid: ``(K,)`` bool, which keypoints of ``layout`` the model really regresses
            (others are zeros and must get zero weight), or ``None``.
        skinning: what the model skins its mesh with, for posing a few vertices without the
            rest (:mod:`smplify.fitting.surface_points`): anny's ``(G (B, J, 3, 3) bone
            rotations, shape coefficients (B, C))``, or ``None``.
    """

    joints: torch.Tensor
    keypoints: torch.Tensor | None = None
    vertices: torch.Tensor | None = None
    layout: str | None = None
    keypoint_valid: torch.Tensor | None = None
    skinning: tuple | None = None


class BodyModel(torch.nn.Module, abc.ABC):
    """A batched, differentiable, float32 skinned body model.

    Subclasses set these attributes in ``__init__``:

    Attributes:
        name: short model name, e.g. ``"anny"`` or ``"smpl"``.
        joint_names: ``J`` joint names; ``joint_names[0]`` is the root.
        parents: ``(J,)`` int array, ``parents[0] == -1``; parents come before children.
        shape_names: ``S`` names of the shape parameters.
        shape_low, shape_high: ``(S,)`` valid range of each shape parameter (``-inf``/``inf``
            where unbounded).
        shape_default: ``(S,)`` the population mean / neutral shape.
        default_fixed_shape: shape parameters a fit holds at their start unless told otherwise
            (:attr:`smplify.fitting.config.FitConfig.fixed_shape`); ``()`` by default.
        sequence_fixed_shape: the same for the windows of a video or frame sequence
            (:func:`smplify.video.sequence_fit.fit_track_window`); ``()`` by default.
        faces: ``(F, 3)`` int64 triangle vertex indices.
        layouts: the keypoint layout names :meth:`forward` can regress.
        part_names: names of the body parts of the part segmentation.
        vertex_part: ``(V,)`` int64, the part index of each vertex.

    ``pose`` is per-joint axis-angle for joints ``1..J-1`` (``(B, J-1, 3)``, radians, each in its
    parent's frame relative to the rest pose); the root's rotation is ``global_orient``.
    """

    name: str
    joint_names: tuple[str, ...]
    parents: np.ndarray
    shape_names: tuple[str, ...]
    shape_low: torch.Tensor
    shape_high: torch.Tensor
    shape_default: torch.Tensor
    default_fixed_shape: tuple[str, ...] = ()
    sequence_fixed_shape: tuple[str, ...] = ()
    faces: torch.Tensor
    layouts: tuple[str, ...]
    part_names: tuple[str, ...]
    vertex_part: torch.Tensor

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_pose_joints(self) -> int:
        """Joints with a pose rotation, the root excluded (``J - 1``)."""
        return len(self.joint_names) - 1

    @property
    def num_shape(self) -> int:
        return len(self.shape_names)

    @property
    def num_vertices(self) -> int:
        return int(self.vertex_part.shape[0])

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)

    @abc.abstractmethod
    def forward(
        self,
        pose: torch.Tensor,
        shape: torch.Tensor,
        global_orient: torch.Tensor,
        transl: torch.Tensor,
        *,
        layout: str | None = None,
        vertices: bool = False,
        rest_offsets: torch.Tensor | None = None,
    ) -> BodyOutput:
        """Pose the bodies.

        Args:
            pose: ``(B, J-1, 3)`` axis-angle per non-root joint, radians.
            shape: ``(B, S)`` shape parameters.
            global_orient: ``(B, 3)`` axis-angle of the root, radians, model frame -> output frame.
            transl: ``(B, 3)`` translation, metres.
            layout: keypoint layout to regress (one of :attr:`layouts`), or ``None``.
            vertices: also return the ``(B, V, 3)`` mesh (slower; the fitter's loss does not need it).
            rest_offsets: ``(B, V, 3)`` or ``(1, V, 3)`` per-vertex displacements (metres, model
                frame) added to the shaped rest mesh before skinning (SMPL+D detail), or ``None``.
                They move ``vertices`` only, never joints or keypoints.
        """

    def keypoint_valid(self, layout: str) -> torch.Tensor:
        """``(K,)`` bool: which keypoints of ``layout`` this model really regresses.

        This default runs one rest-pose forward; adapters override it with a table lookup.
        """
        with torch.no_grad():
            out = self.forward(**self.zero_params(1), layout=layout)
        if out.keypoint_valid is None:
            return torch.ones(out.keypoints.shape[1], dtype=torch.bool)
        return out.keypoint_valid.bool()

    def zero_params(self, batch: int = 1, device=None) -> dict[str, torch.Tensor]:
        """Rest pose, default shape: a dict of ``pose, shape, global_orient, transl`` tensors."""
        dev = device if device is not None else self.shape_default.device
        return {
            "pose": torch.zeros(batch, self.num_pose_joints, 3, device=dev),
            "shape": self.shape_default.to(dev).expand(batch, -1).clone(),
            "global_orient": torch.zeros(batch, 3, device=dev),
            "transl": torch.zeros(batch, 3, device=dev),
        }
