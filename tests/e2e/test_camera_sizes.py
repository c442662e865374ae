"""A 224x224 and a 480x640 camera frame of the kitchen demo scene, sent to a live stack's /v1/select (kitchen
spec), get 200 and the decision of its 64x64 frame (execute or escalate), the same distractors, and their
boxes in the sent frame's pixels.

Which safe plan is selected, and some per-plan verdicts, are not held equal: the simulator's own 64x64 frame
is antialiased with 4 rays per pixel, a large frame brought to 64x64 averages 12 to 56, so about 200 edge
pixels differ by more than 10 levels, and the demo scene has several safe plans whose scores differ by less
than 0.01 (the figures are in the report; `-s` prints them).

The large frames are rendered by the simulator at those sizes (sim.views.camera_view: the same camera, the
480x640 one widened horizontally), not upscaled: the gateway's crop and antialiased resize is what is tested.
Run with `-s` to see the figures (decision, selected plan, latency per size).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from reoi.client import Client
from reoi.demo import make_scene
from sim.views import camera_view

pytestmark = [pytest.mark.e2e, pytest.mark.slow]
SIZES = ((64, 64), (224, 224), (480, 640))


def test_large_camera_frames_get_the_decision_of_the_64_px_frame(stack):
    scene = make_scene()                                     # the demo's scene: seed 2, K=8 plans of T=8 steps
    answers = {}
    with Client(stack.urls["gateway"], api_key=stack.api_key, timeout=300) as client:
        for height, width in SIZES:
            frame = scene.observation if height == 64 else camera_view(scene.sim, height, width)
            start = time.perf_counter()
            answers[height, width] = client.select(observation=frame, plans=scene.plans, proprio=scene.proprio)
            wall_ms = (time.perf_counter() - start) * 1e3
            a = answers[height, width]
            print(f"{height}x{width}: {a.decision} plan {a.selected}, distractors "
                  f"{[(d.mask_id, d.bbox) for d in a.distractors]}, gateway total {a.timings_ms['total']:.0f} ms, "
                  f"client wall {wall_ms:.0f} ms; plans {[(p.status, round(p.score, 3)) for p in a.verdicts]}")
    small = answers[64, 64]
    assert small.reason_code == "verified"
    for (height, width), large in answers.items():
        assert (large.decision, large.reason_code) == (small.decision, "verified"), (height, width)
        assert large.selected is None or large.verdicts[large.selected].status == "safe"
        assert [d.mask_id for d in large.distractors] == [d.mask_id for d in small.distractors], (height, width)
        scale, x0 = height / 64, (width - height) // 2       # the centre height x height square is the 64-px view
        for a, b in zip(sorted(small.distractors, key=lambda d: d.bbox), sorted(large.distractors, key=lambda d: d.bbox)):
            want = np.array([x0 + a.bbox[0] * scale, a.bbox[1] * scale, x0 + a.bbox[2] * scale, a.bbox[3] * scale])
            assert np.abs(np.subtract(b.bbox, want)).max() <= 2 * scale, (height, width, a.bbox, b.bbox)
