"""Checkpoint folders, without torch: where training writes by default, and the error the embedded
loaders raise when a folder does not fit their model (so the CLI can name it without importing torch).

Training never writes into the shipped `checkpoints/` unless told to: by default each run gets its own
`out/train/<name>-<UTC timestamp>/`; `--out checkpoints/...` must be given on purpose.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

TRAIN_ROOT = Path(__file__).resolve().parent.parent / "out" / "train"


class CheckpointMismatch(ValueError):
    """A checkpoint folder whose config.json or model.safetensors does not fit the model that loads it."""


@contextmanager
def loading(folder: Path, model: str) -> Iterator[None]:
    """Around building a model from `folder`: a config of another model, tensors of other shapes or a broken
    file become CheckpointMismatch naming the folder and `model`; a missing file stays an OSError."""
    try:
        yield
    except OSError:
        raise
    except Exception as exc:
        raise CheckpointMismatch(f"{folder} does not fit the {model}: {' '.join(str(exc).split())[:240]}") from exc


def default_train_dir(name: str, root: Path | None = None) -> Path:
    """A new run folder `<root or TRAIN_ROOT>/<name>-YYYYmmdd-HHMMSS` (UTC); `-2`, `-3`, ... if it exists already."""
    root = root if root is not None else TRAIN_ROOT
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    folder, n = Path(root) / f"{name}-{stamp}", 1
    while folder.exists():
        n += 1
        folder = Path(root) / f"{name}-{stamp}-{n}"
    return folder
