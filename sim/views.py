"""The simulator's current scene seen by its camera at another resolution: what a robot's 224x224 or
480x640 camera would send for the scene whose 64x64 frame the world model sees.

A frame wider than tall keeps the camera's vertical field of view and widens the horizontal one (a
real wide-angle sensor), so its centred height x height square is exactly the default camera's view at
height pixels: what the gateway's centre crop (the kitchen spec's `fit: crop`) takes from it.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from sim.camera import Camera, CameraParams
from sim.render import Renderer
from sim.simulator import Simulator


def camera_view(sim: Simulator, height: int, width: int) -> np.ndarray:
    """sim's current state -> height,width,3 uint8 RGB (width >= height) from the same camera pose."""
    if width < height:
        raise ValueError(f"need width >= height, got {height}x{width}")
    params = sim.renderer.camera.params
    tan_half = math.tan(math.radians(params.fov_deg) / 2) * width / height
    wide = CameraParams(position=params.position, look_at=params.look_at, up_hint=params.up_hint,
                        fov_deg=math.degrees(2 * math.atan(tan_half)), image_size=width)
    view = copy.copy(sim)                          # the same state, another renderer
    view.renderer = Renderer(Camera(wide))
    view._static = view.renderer.static_layer([p for e in sim.entities for p in e.primitives])
    rgb = view.observe().rgb                       # width x width; its centre rows are the height-px view
    y0 = (width - height) // 2
    return np.ascontiguousarray(rgb[y0:y0 + height])
