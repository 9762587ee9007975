"""The numpy PLY encoder reads back in trimesh exactly: positions, faces, normals, colours."""

from __future__ import annotations

import io

import numpy as np
import pytest
import trimesh

from smplify.io.ply_bytes import ply_bytes
from smplify.render.scene import vertex_normals


def _box():
    m = trimesh.creation.box(extents=(0.4, 1.7, 0.3))
    v = np.asarray(m.vertices, np.float32) + np.float32([0.1, -0.2, 3.0])
    return v, np.asarray(m.faces, np.int64)


def test_trimesh_reads_back_every_field():
    v, f = _box()
    n = vertex_normals(v, f)
    rgba = np.random.default_rng(0).integers(0, 256, (len(v), 4)).astype(np.uint8)
    m = trimesh.load(io.BytesIO(ply_bytes(v, f, n, rgba)), file_type="ply", process=False)
    np.testing.assert_array_equal(np.asarray(m.vertices, np.float32), v)
    np.testing.assert_array_equal(m.faces, f)
    np.testing.assert_array_equal(m.visual.vertex_colors, rgba)
    # trimesh keeps the file's normals when it is not asked to process the mesh
    np.testing.assert_allclose(m.vertex_normals, n, atol=1e-6)
    # the header's counts match the data: a second mesh after this one would start at the right byte
    data = ply_bytes(v, f, n, rgba)
    head = data[:data.index(b"end_header\n") + 11].decode()
    assert f"element vertex {len(v)}" in head and f"element face {len(f)}" in head
    assert len(data) == len(head) + len(v) * 28 + len(f) * 13


def test_outward_normals_on_a_closed_mesh():
    v, f = _box()
    n = vertex_normals(v, f)
    centre = v.mean(0)
    assert (np.einsum("ij,ij->i", n, v - centre) > 0).all()


@pytest.mark.parametrize("bad", ["faces", "colors"])
def test_wrong_shapes_raise(bad):
    v, f = _box()
    n = vertex_normals(v, f)
    rgba = np.zeros((len(v), 4), np.uint8)
    with pytest.raises(ValueError):
        if bad == "faces":
            ply_bytes(v, f + len(v), n, rgba)
        else:
            ply_bytes(v, f, n, rgba[:, :3])
