"""Hand-made scenes for the simulator tests."""

from __future__ import annotations

from sim.scene import PEPPER_RADII, Board, Distractor, Pan, Scene, Stove, TaskLayout

PEPPER_XY = (-0.35, 0.0)
PAN_XY = (0.35, 0.0)


def make_scene(distractors: list[Distractor] | None = None, pepper_xy=PEPPER_XY) -> Scene:
    board = Board(center=(-0.35, 0.0))
    stove = Stove(center=PAN_XY)
    pan = Pan(center=PAN_XY, base_z=stove.height + 0.004, handle_yaw=1.5708)
    layout = TaskLayout(pepper=(*pepper_xy, board.top + PEPPER_RADII[2]), board=board, stove=stove, pan=pan)
    return Scene(layout=layout, spoon=None, distractors=list(distractors or []), gripper_start=(0.0, 0.1, 0.36))


def corridor_box(height: float = 0.15) -> Distractor:
    return Distractor(name="test_box", shape="box", center=(0.0, 0.0), footprint=(0.12, 0.12), height=height,
                      color=(200, 0, 200))


def pick_and_place(z_transit: float = 0.35, grasp_offset: float = 0.0) -> list[tuple[float, float, float, float]]:
    """A hand-written 8-step plan for make_scene(): grasp, carry at z_transit, drop in the pan."""
    px, py = PEPPER_XY[0] + grasp_offset, PEPPER_XY[1]
    pz = Board(center=(0, 0)).top + PEPPER_RADII[2]
    cx, cy = PAN_XY
    return [(px, py, 0.2, 0), (px, py, pz, 0), (px, py, pz, 1), (px, py, z_transit, 1), (0.0, 0.0, z_transit, 1),
            (cx, cy, 0.22, 1), (cx, cy, 0.22, 0), (cx, cy, 0.35, 0)]
