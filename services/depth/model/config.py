"""Depth-network config: a plain dataclass (no torch), stored as the checkpoint's `config.json`."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

# The shipped kitchen checkpoint's frame size: the default of a config.json that does not name it (checkpoints
# from before the task spec). services/depth/fit.py compares a checkpoint's size with the spec's camera.
LEGACY_IMAGE_SIZE = 64


@dataclass
class DepthNetConfig:
    """A U-Net from rgb: N,H,W,3 to depth: N,H,W (metres along the optical axis).

    `widths[i]` is the channel count at resolution image_size / 2**i; the last entry is the bottleneck.
    The camera is fixed, so the network predicts log-depth as an offset from a per-pixel prior, the
    log-depth of the empty room and table (a weights buffer, `prior_log: H,W`, filled in by the
    trainer from the simulator), clamped to [depth_min, depth_max]. `coord_channels` appends the
    pixel's (x, y) in [-1, 1] and the centred prior to the input.
    """

    image_size: int = LEGACY_IMAGE_SIZE
    widths: tuple[int, ...] = (8, 16, 32, 64, 96)
    coord_channels: bool = True
    depth_min: float = 0.05
    depth_max: float = 10.0

    def __post_init__(self) -> None:
        self.widths = tuple(int(w) for w in self.widths)
        if len(self.widths) < 2 or min(self.widths) < 1:
            raise ValueError(f"widths needs >= 2 positive entries, got {self.widths}")
        if self.image_size % 2 ** (len(self.widths) - 1):
            raise ValueError(f"image_size {self.image_size} must be divisible by 2**{len(self.widths) - 1}")
        if not 0 < self.depth_min < self.depth_max:
            raise ValueError(f"need 0 < depth_min < depth_max, got {self.depth_min}, {self.depth_max}")

    @property
    def in_channels(self) -> int:
        return 3 + (3 if self.coord_channels else 0)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "DepthNetConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown depth config keys: {sorted(unknown)}")
        return cls(**data)

    def save(self, path: Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: Path) -> "DepthNetConfig":
        return cls.from_dict(json.loads(Path(path).read_text()))
