"""Mesh tables cached on disk: the same array as computed, keyed by everything it comes from."""

import numpy as np

from smplify.fitting.proximity import ring_triangles
from smplify.fitting.table_cache import cached_table


def test_cached_table_is_the_computed_one_and_follows_its_inputs(tmp_path, monkeypatch):
    import trimesh

    monkeypatch.setenv("SMPLIFY_CACHE_DIR", str(tmp_path))
    m = trimesh.creation.icosphere(subdivisions=2)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    calls = []

    def compute(v=v, w=8):
        calls.append(1)
        return ring_triangles(v, f, w)

    a = cached_table("ring_triangles", (v, f), (8,), compute)
    b = cached_table("ring_triangles", (v, f), (8,), compute)
    assert len(calls) == 1 and np.array_equal(a, b) and b.dtype == a.dtype
    assert np.array_equal(b, ring_triangles(v, f, 8))
    v2 = v * 1.1                                  # another mesh: computed again, its own table
    c = cached_table("ring_triangles", (v2, f), (8,), lambda: compute(v2))
    cached_table("ring_triangles", (v, f), (6,), lambda: compute(v, 6))
    assert len(calls) == 3 and np.array_equal(c, ring_triangles(v2, f, 8))
    for p in (tmp_path / "tables").iterdir():     # a damaged file: computed again
        p.write_bytes(b"garbage")
    assert np.array_equal(cached_table("ring_triangles", (v, f), (8,), compute), a) and len(calls) == 4
