"""What a depth checkpoint was trained for, read from its `config.json` (no torch): image size and the
depth range it predicts; and whether a TaskSpec fits it. Old checkpoints get the DepthNetConfig defaults."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from services.depth.model.config import DepthNetConfig
from shared.backends import checkpoint_mismatches as shared_checkpoint_mismatches, image_mismatch

CONFIG_FILE = "config.json"
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(DepthNetConfig) if f.default is not dataclasses.MISSING}


def trained_for(folder: Path) -> dict:
    """-> {image: (H, W), depth_min, depth_max} (metres)."""
    cfg = {**_DEFAULTS, **json.loads((Path(folder) / CONFIG_FILE).read_text())}
    size = int(cfg["image_size"])
    return {"image": (size, size), "depth_min": float(cfg["depth_min"]), "depth_max": float(cfg["depth_max"])}


def mismatches(trained: dict, spec) -> list[str]:
    out = image_mismatch(trained["image"], spec, "takes")
    if not trained["depth_min"] <= spec.depth.near_m < spec.depth.far_m <= trained["depth_max"]:
        out.append(f"depth: the spec's range {spec.depth.near_m}..{spec.depth.far_m} m is outside the checkpoint's "
                   f"{trained['depth_min']}..{trained['depth_max']} m")
    return out


def checkpoint_mismatches(folder: Path, spec) -> list[str]:
    return shared_checkpoint_mismatches(folder, spec, trained_for, mismatches, CONFIG_FILE)
