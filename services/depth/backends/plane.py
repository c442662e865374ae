"""The `plane` depth backend: a top-down camera over a flat table, depth from what each pixel shows.

For a camera looking straight down on a planar scene (the push spec: a pusher pushing a block on a table),
every object rests on the table and nothing stands on anything else; the pusher is above everything it
touches. The depth of a pixel is then exactly the camera height minus the height of the top surface it
shows, and that height is fixed by what it is: `spec.depth.plane.heights_m` per role (table and goal zone 0;
target and objects their own; the robot the largest). What a pixel is comes from the same colour prototypes
the opencv segmentation uses (`settings.segmentation_prototypes`): a known instance's colour gives its role
(the prototypes' label), table and background colours give the table, and a colour no prototype explains
(a novel distractor) gives the `object` height. So no network is needed and nothing is learned; what this
gives up is only the height profile inside one object (a top-down view of a flat-topped object has none).

images: N,H,W,3 uint8 -> depth: N,H,W float32 metres (larger is farther).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.depth.backends.base import DepthBackend
from services.segmentation.backends.colour_model import PROTOTYPES_FILE, UNKNOWN, ColourModel, Prototypes
from services.segmentation.backends.opencv import MAX_DISTANCE


class PlaneDepth(DepthBackend):
    name = "plane"

    def __init__(self, plane, prototypes: Prototypes, source: str = "prototypes", max_distance: float = MAX_DISTANCE):
        """plane: shared.spec.PlaneDepth (camera_height_m, heights_m per role)."""
        if plane is None:
            raise ValueError("the plane depth backend needs the spec's depth.plane section (camera_height_m, heights_m)")
        self.plane = plane
        self.prototypes = prototypes
        self.colours = ColourModel(prototypes, max_distance)
        self._source = source
        depth_of_class = np.full(256, plane.camera_height_m - plane.height_of("object"), np.float32)   # UNKNOWN
        for i, proto in enumerate(prototypes.classes):
            role = "support" if proto.instance is None else prototypes.instance_labels[proto.instance]
            depth_of_class[i] = plane.camera_height_m - (0.0 if proto.instance is None else plane.height_of(role))
        depth_of_class[UNKNOWN] = plane.camera_height_m - plane.height_of("object")
        self._depth_of_class = depth_of_class

    @classmethod
    def from_settings(cls, settings) -> "PlaneDepth":
        from shared.spec import spec_of

        path = Path(settings.segmentation_prototypes or PROTOTYPES_FILE)
        return cls(spec_of(settings).depth.plane, Prototypes.load(path), source=path.name)

    @property
    def model(self) -> str:
        heights = ", ".join(f"{role} {h:g}" for role, h in sorted(self.plane.heights_m.items()))
        return f"plane(camera {self.plane.camera_height_m:g} m; heights {heights or 'none'} m; colours {self._source})"

    def spec_mismatches(self, spec) -> list[str]:
        """The spec's plane section must be the one loaded, put the robot nearest, and lie in its depth range."""
        plane = spec.depth.plane
        if plane is None:
            return ["depth.plane: the spec has no plane section, the plane depth backend needs one"]
        out = []
        if plane != self.plane:
            out.append("depth.plane: the spec's plane differs from the one loaded")
        heights = plane.heights_m
        if heights and heights.get("robot", 0.0) < max(heights.values()):
            out.append(f"depth.plane.heights_m: the robot ({heights.get('robot', 0.0)} m) must be the highest, "
                       f"it is above everything it touches")
        nearest, farthest = plane.camera_height_m - max([0.0, *heights.values()]), plane.camera_height_m
        if not spec.depth.near_m <= nearest <= farthest <= spec.depth.far_m:
            out.append(f"depth: the plane's depths {nearest:g}..{farthest:g} m are outside the spec's range "
                       f"{spec.depth.near_m:g}..{spec.depth.far_m:g} m")
        return out

    def estimate(self, images: np.ndarray) -> np.ndarray:
        """images: N,H,W,3 uint8 -> depth: N,H,W float32."""
        index = ColourModel.index(images)
        return self._depth_of_class[self.colours.on_table_class[index]]
