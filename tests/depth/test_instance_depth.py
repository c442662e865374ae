"""Per-instance median depth on a hand-made depth map."""

import numpy as np

from services.depth.serving import instance_depths


def test_medians_per_instance():
    depth = np.full((4, 4), 9.0, np.float32)
    ids = np.zeros((4, 4), np.int32)
    ids[0, :3] = 1
    depth[0, :3] = [1.0, 3.0, 2.0]          # odd count: median 2
    ids[1:3, 0:2] = 4
    depth[1:3, 0:2] = [[5.0, 6.0], [7.0, 100.0]]  # even count: (6 + 7) / 2, robust to the outlier
    out = instance_depths(depth, ids)
    assert [(d.id, d.depth) for d in out] == [(1, 2.0), (4, 6.5)]


def test_no_instances_gives_empty_list():
    assert instance_depths(np.ones((2, 2), np.float32), np.zeros((2, 2), np.int32)) == []
