"""The scene every VLM test asks about: a distractor request (five instances, one of them the target)
and a verify request whose every frame is recognisable by its grey level."""

from __future__ import annotations

import base64

import cv2
import numpy as np

from shared.contracts import DistractorRequest, Instance, VerifyRequest
from shared.tensors import encode_array, encode_png

# id -> (label, bbox); 9 is the target: a VLM naming it must not get the pepper inpainted away
INSTANCES = {1: ("robot", (0, 0, 16, 12)), 2: ("object", (4, 40, 12, 48)), 5: ("object", (20, 44, 28, 52)),
             8: ("object", (44, 40, 52, 48)), 9: ("target", (30, 30, 36, 36))}


def scene_frame(seed: int = 0) -> np.ndarray:
    """64,64,3 uint8: a white table with one coloured square per instance."""
    rng = np.random.default_rng(seed)
    frame = np.full((64, 64, 3), 235, np.uint8)
    for x0, y0, x1, y1 in (bbox for _, bbox in INSTANCES.values()):
        frame[y0:y1, x0:x1] = rng.integers(0, 200, 3)
    return frame


def distractor_request(with_overlay: bool = True) -> DistractorRequest:
    frame0 = scene_frame()
    id_map = np.zeros((64, 64), np.int32)
    instances = []
    for iid, (label, (x0, y0, x1, y1)) in INSTANCES.items():
        id_map[y0:y1, x0:x1] = iid
        instances.append(Instance(id=iid, label=label, name=label, score=0.9, bbox=[x0, y0, x1, y1],
                                  area=(x1 - x0) * (y1 - y0)))
    overlay = np.repeat(np.repeat(frame0, 4, axis=0), 4, axis=1)
    overlay[::32] = 0  # anything that tells it apart from an upscaled frame 0
    return DistractorRequest(
        frame0=encode_array(frame0), frame_k=encode_array(np.full_like(frame0, 235)), id_map=encode_array(id_map),
        instances=instances, overlay=encode_png(overlay) if with_overlay else None, k=5,
    )


def verify_request(plans: int = 3, steps: int = 6) -> VerifyRequest:
    """Plan k, step t is a frame of grey level 10 * (k * steps + t) + 5: each one recognisable."""
    values = 10 * np.arange(plans * steps).reshape(plans, steps) + 5
    frames = np.broadcast_to(values[:, :, None, None, None], (plans, steps, 64, 64, 3)).astype(np.uint8)
    return VerifyRequest(
        instruction="Pick up the green pepper and put it in the pan without touching anything else.",
        frames=encode_array(frames), id_maps=encode_array(np.zeros((plans, steps, 64, 64), np.int32)),
        instances=[[[] for _ in range(steps)] for _ in range(plans)],
        depth=encode_array(np.ones((plans, steps, 64, 64), np.float32)),
    )


def decode_data_url(url: str) -> np.ndarray:
    prefix = "data:image/png;base64,"
    assert url.startswith(prefix), url[:40]
    raw = base64.b64decode(url[len(prefix):], validate=True)
    assert raw[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
