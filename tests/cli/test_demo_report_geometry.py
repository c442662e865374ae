"""The demo report's metres come from the spec's camera, not the kitchen simulator's."""

from __future__ import annotations

import numpy as np
import pytest

from reoi.demo_report import metres_per_pixel
from shared.spec import load_spec


def test_kitchen_metres_per_pixel_match_the_simulator_camera():
    from sim.camera import CameraParams

    cam = CameraParams()
    distance = float(np.linalg.norm(np.subtract(cam.position, cam.look_at)))
    field = 2 * distance * np.tan(np.radians(cam.fov_deg) / 2) / cam.image_size   # the pinhole's m/px at the centre
    assert metres_per_pixel(load_spec("kitchen").camera.projection) == pytest.approx(field, rel=0.05)


def test_push_metres_per_pixel_are_its_orthographic_scale():
    assert metres_per_pixel(load_spec("push").camera.projection) == pytest.approx(1 / 160)


def test_no_projection_no_metres():
    assert metres_per_pixel(None) is None
