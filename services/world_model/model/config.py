"""World-model architecture config: a plain dataclass (no torch), stored as the checkpoint's `config.json`.

Names follow DINO-WM's hyperparameter table where one exists (num_hist, num_pred, action_emb_dim,
proprio_emb_dim, concat_dim, frameskip); the rest describe our small embedded encoder/decoder/predictor.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

# The shipped kitchen checkpoints' shapes: the defaults of a config.json that does not name them (checkpoints
# from before the task spec). A checkpoint's own fields win, and services/world_model/fit.py compares them
# with the spec; serving never reads a shape from here.
LEGACY_IMAGE_SIZE, LEGACY_ACTION_DIM, LEGACY_PROPRIO_DIM = 64, 4, 4


@dataclass
class NormStats:
    """Per-dimension mean/std of actions and proprio over the training set (DINO-WM's normalize_action).
    The defaults are the kitchen's 4-d identity; other dims come with their own lists (or `identity(a, p)`)."""

    action_mean: list[float] = field(default_factory=lambda: [0.0] * LEGACY_ACTION_DIM)
    action_std: list[float] = field(default_factory=lambda: [1.0] * LEGACY_ACTION_DIM)
    proprio_mean: list[float] = field(default_factory=lambda: [0.0] * LEGACY_PROPRIO_DIM)
    proprio_std: list[float] = field(default_factory=lambda: [1.0] * LEGACY_PROPRIO_DIM)

    def __post_init__(self) -> None:
        for name in ("action", "proprio"):
            mean, std = getattr(self, f"{name}_mean"), getattr(self, f"{name}_std")
            if not mean or len(mean) != len(std):
                raise ValueError(f"{name} stats need as many mean as std entries (>= 1), got {len(mean)}/{len(std)}")
            if any(s <= 0 for s in std):
                raise ValueError(f"{name}_std must be positive, got {std}")

    @classmethod
    def identity(cls, action_dim: int, proprio_dim: int) -> "NormStats":
        return cls([0.0] * action_dim, [1.0] * action_dim, [0.0] * proprio_dim, [1.0] * proprio_dim)


@dataclass
class WorldModelConfig:
    """Shapes and sizes of the world model. `P = grid**2` patch tokens of `latent_dim` per frame."""

    image_size: int = LEGACY_IMAGE_SIZE
    action_dim: int = LEGACY_ACTION_DIM
    proprio_dim: int = LEGACY_PROPRIO_DIM
    grid: int = 8  # patch grid side: P = grid * grid latent tokens per frame
    latent_dim: int = 48  # D: visual feature size per patch
    encoder_channels: tuple[int, ...] = (32, 64)  # conv widths before the last stride-2 conv to `grid`
    decoder_channels: tuple[int, ...] = (96, 64, 32)  # widths from grid resolution up to the image
    decoder_res_up: bool = True  # a residual block after the first upsampling (costly at 2x grid resolution)
    action_emb_dim: int = 10
    proprio_emb_dim: int = 10
    concat_dim: int = 1  # 1: embeddings concatenated to each patch's features (DINO-WM concat_dim=1)
    num_action_repeat: int = 1
    num_proprio_repeat: int = 1
    num_hist: int = 3
    num_pred: int = 1
    frameskip: int = 1
    pred_width: int = 128  # transformer width (tokens are projected from/to the concatenated token dim)
    pred_depth: int = 4
    pred_heads: int = 4
    pred_mlp_ratio: float = 2.0
    residual_pred: bool = True  # predictor outputs a delta added to the current frame's tokens
    norm: NormStats = field(default_factory=NormStats)
    # Spatial action features (off when None): the camera's 3x4 projection matrix (world metres -> homogeneous
    # pixel coordinates of an image_size frame) and the arm's mount point. Each patch token then also gets
    # where the action's waypoint lands in the image (see model.spatial). "sim" resolves, at training time,
    # to the simulator's calibrated camera and the robot's shoulder (services.world_model.train).
    camera_projection: list[list[float]] | str | None = None
    robot_base: list[float] | str | None = None
    spatial_sigma_px: float = 4.0
    spatial_features: int = 2  # 2: waypoint + arm segment; 3: + where the gripper is when the action starts
    # What the action and proprio entries are (the kitchen's defaults: x, y, z, gripper): the first
    # `position_dims` entries of both are the end effector's position in metres (sub-steps split moves along
    # them, spatial features project them); entry `gripper_index` of both is the gripper (command / closed,
    # thresholded at 0.5), None when the robot has none (e.g. a planar pusher: position_dims 2, gripper None).
    position_dims: int = 3
    gripper_index: int | None = 3
    max_step_m: float = 0.45  # the farthest one action moves the end effector (sub-steps cap moves at it)

    def __post_init__(self) -> None:
        if isinstance(self.norm, dict):
            self.norm = NormStats(**self.norm)
        if (len(self.norm.action_mean), len(self.norm.proprio_mean)) != (self.action_dim, self.proprio_dim):
            raise ValueError(f"norm stats have {len(self.norm.action_mean)}-d actions and {len(self.norm.proprio_mean)}-d "
                             f"proprio, the model {self.action_dim} and {self.proprio_dim}")
        self.encoder_channels = tuple(self.encoder_channels)
        self.decoder_channels = tuple(self.decoder_channels)
        down = self.image_size // self.grid
        if self.image_size % self.grid or down & (down - 1) or down < 2:
            raise ValueError(f"image_size/grid must be a power of two >= 2, got {self.image_size}/{self.grid}")
        n_down = down.bit_length() - 1
        if len(self.encoder_channels) != n_down - 1:
            raise ValueError(f"encoder_channels needs {n_down - 1} entries for {n_down} stride-2 convs")
        if len(self.decoder_channels) != n_down:
            raise ValueError(f"decoder_channels needs {n_down} entries for {n_down} upsamplings")
        if self.concat_dim != 1 or self.num_action_repeat != 1 or self.num_proprio_repeat != 1:
            raise ValueError("only concat_dim=1 with repeat 1 is implemented")
        if self.num_pred != 1 or self.frameskip != 1:
            raise ValueError("only num_pred=1, frameskip=1 are implemented (as in the paper's table)")
        if self.num_hist < 1:
            raise ValueError("num_hist must be >= 1")
        if self.pred_width % self.pred_heads:
            raise ValueError("pred_width must be divisible by pred_heads")
        if min(self.latent_dim, self.action_emb_dim, self.proprio_emb_dim, self.pred_depth) < 1:
            raise ValueError("dimensions must be positive")
        if isinstance(self.camera_projection, list):
            if len(self.camera_projection) != 3 or any(len(row) != 4 for row in self.camera_projection):
                raise ValueError("camera_projection must be a 3x4 matrix")
            if not isinstance(self.robot_base, list) or len(self.robot_base) != 3:
                raise ValueError("robot_base must be [x, y, z] when camera_projection is set")
        if not 1 <= self.position_dims <= min(self.action_dim, self.proprio_dim):
            raise ValueError(f"position_dims must be in 1..min(action_dim, proprio_dim), got {self.position_dims}")
        if self.gripper_index is not None and not self.position_dims <= self.gripper_index < min(
                self.action_dim, self.proprio_dim):
            raise ValueError(f"gripper_index must be None or an action/proprio entry after the position, got "
                             f"{self.gripper_index}")
        if self.max_step_m <= 0:
            raise ValueError("max_step_m must be > 0")
        if self.camera_projection is not None and self.position_dims not in (2, 3):
            raise ValueError("spatial action features (camera_projection) need 2-d (on the table, z = 0) or 3-d "
                             "positions (position_dims 2 or 3)")
        if self.spatial_features not in (2, 3):
            raise ValueError("spatial_features must be 2 or 3")
        if self.spatial_sigma_px <= 0:
            raise ValueError("spatial_sigma_px must be > 0")

    @property
    def spatial_actions(self) -> bool:
        return self.camera_projection is not None

    @property
    def spatial_dim(self) -> int:
        """Per-patch spatial action features (waypoint heat, arm-segment heat) when enabled."""
        return self.spatial_features if self.spatial_actions else 0

    @property
    def num_patches(self) -> int:
        return self.grid * self.grid

    @property
    def token_dim(self) -> int:
        """Visual + proprio + action features of one patch token (concat_dim=1)."""
        return self.latent_dim + self.proprio_emb_dim + self.action_emb_dim + self.spatial_dim

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "WorldModelConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown world-model config keys: {sorted(unknown)}")
        return cls(**data)

    def save(self, path: Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: Path) -> "WorldModelConfig":
        return cls.from_dict(json.loads(Path(path).read_text()))
