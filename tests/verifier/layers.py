"""Hand-made predicted layers with known answers: a 64x64 scene drawn from rectangles.

Layout (rows y, cols x, half-open): board (support #4) on the left, pan (goal #3) on the right, the
pepper (target #2) on the board, the robot (#1) painted last (nearest) where a step puts it.
Depth (metres): table 1.00, board 0.99, pan 0.97, pepper 0.96, robot as given per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.contracts import Instance, StaticLayer
from shared.tensors import encode_array

H = W = 64
Rect = tuple[int, int, int, int]  # y0, y1, x0, x1
BOARD: Rect = (36, 46, 4, 22)
PAN: Rect = (28, 42, 42, 58)
PEPPER_START: Rect = (37, 41, 10, 14)
ROBOT, PEPPER, PAN_ID, BOARD_ID, SPOON = 1, 2, 3, 4, 6
_LABELS = {ROBOT: ("robot", "robot"), PEPPER: ("target", "pepper"), PAN_ID: ("goal", "pan"),
           BOARD_ID: ("support", "cutting_board"), SPOON: ("object", "spoon")}


@dataclass
class Step:
    robot: Rect
    robot_depth: float = 0.80
    pepper: Rect | None = PEPPER_START  # None: not visible
    pepper_depth: float = 0.96
    spoon: Rect | None = None
    spoon_depth: float = 0.95


def render(step: Step) -> tuple[np.ndarray, np.ndarray, list[Instance]]:
    """-> id_map H,W int32, depth H,W float32, instances."""
    ids = np.zeros((H, W), np.int32)
    depth = np.full((H, W), 1.0, np.float32)
    parts = [(BOARD_ID, BOARD, 0.99), (PAN_ID, PAN, 0.97), (SPOON, step.spoon, step.spoon_depth),
             (PEPPER, step.pepper, step.pepper_depth), (ROBOT, step.robot, step.robot_depth)]
    for iid, rect, d in parts:
        if rect is None:
            continue
        y0, y1, x0, x1 = rect
        ids[y0:y1, x0:x1] = iid
        depth[y0:y1, x0:x1] = d
    instances = []
    for iid in np.unique(ids[ids > 0]):
        ys, xs = np.nonzero(ids == iid)
        label, name = _LABELS[int(iid)]
        instances.append(Instance(id=int(iid), label=label, name=name, score=1.0,
                                  bbox=[int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1],
                                  area=int(xs.size)))
    return ids, depth, instances


def plans(*steps_per_plan: list[Step]) -> tuple[np.ndarray, np.ndarray, list[list[list[Instance]]]]:
    """K plans of T steps -> id_maps K,T,H,W int32, depth K,T,H,W float32, K x T instance lists."""
    rendered = [[render(s) for s in steps] for steps in steps_per_plan]
    id_maps = np.stack([np.stack([r[0] for r in plan]) for plan in rendered])
    depth = np.stack([np.stack([r[1] for r in plan]) for plan in rendered])
    return id_maps, depth, [[r[2] for r in plan] for plan in rendered]


def static_layer(rect: Rect, depth: float, layer_id: int = 7) -> StaticLayer:
    mask = np.zeros((H, W), np.uint8)
    y0, y1, x0, x1 = rect
    mask[y0:y1, x0:x1] = 1
    return StaticLayer(id=layer_id, mask=encode_array(mask), depth=encode_array(np.full((H, W), depth, np.float32)))


def pick_and_place(via_x: int = 30, via_depth: float = 0.80, end: Rect = (33, 37, 48, 52)) -> list[Step]:
    """Grasp the pepper from above, lift it, carry it through column via_x, put it at `end`."""
    lifted = (29, 33, 10, 14)
    ey0, ey1, ex0, ex1 = end
    return [
        Step(robot=(20, 30, 10, 14)),  # above the pepper
        Step(robot=(29, 37, 10, 14), robot_depth=0.93),  # down on it (touching the pepper is fine)
        Step(robot=(21, 29, 10, 14), pepper=lifted, pepper_depth=0.81),  # lifted
        Step(robot=(21, 29, via_x, via_x + 4), robot_depth=via_depth,
             pepper=(29, 33, via_x, via_x + 4), pepper_depth=via_depth + 0.01),  # carried across
        Step(robot=(ey0 - 8, ey0, ex0, ex1), robot_depth=0.90, pepper=end, pepper_depth=0.91),  # over the goal
        Step(robot=(ey0 - 14, ey0 - 6, ex0, ex1), pepper=end, pepper_depth=0.95),  # released, gripper up
    ]
