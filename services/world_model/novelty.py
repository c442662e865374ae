"""Patch-latent novelty (PatchCore-style): how far each encoder patch is from everything seen in clean scenes.

A `NoveltyBank` holds M patch latents (M,D float32), a greedy k-centre coreset of the encoder's patches on
clean, training-like scenes (`reoi train novelty-bank`, services/world_model/novelty_build.py). A patch's
score is the L2 distance to its nearest bank latent; `ratio_map` divides it by the bank's `threshold`
(a high quantile of the highest patch score on clean calibration scenes), so 1.0 means "as far from the
bank as the farthest patch of a clean scene usually is", whatever the backend's latent scale.

Files beside the world-model checkpoint: `novelty_bank.safetensors` ({"bank": M,D float32}) and
`novelty_bank.json` (format, threshold, backend, model, grid, provenance: the scene seeds used).
numpy + safetensors only: the serving code loads it without torch; building it needs the backend.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BANK_FILE = "novelty_bank.safetensors"
BANK_META = "novelty_bank.json"
FORMAT = "reoi-novelty-bank/1"
CHUNK = 4096   # query rows per distance block (bounds memory: CHUNK x M floats)


def nearest_distances(queries: np.ndarray, bank: np.ndarray) -> np.ndarray:
    """queries: N,D, bank: M,D float32 -> N float32 L2 distance of each query to its nearest bank row."""
    q = np.asarray(queries, np.float32)
    b = np.asarray(bank, np.float32)
    b2 = (b * b).sum(1)
    out = np.empty(len(q), np.float32)
    for i in range(0, len(q), CHUNK):
        block = q[i:i + CHUNK]
        d2 = (block * block).sum(1)[:, None] + b2[None] - 2.0 * block @ b.T
        out[i:i + CHUNK] = np.sqrt(np.maximum(d2.min(1), 0.0))
    return out


def greedy_coreset(points: np.ndarray, size: int, seed: int = 0) -> np.ndarray:
    """k-centre greedy (PatchCore's coreset): indices of `size` rows of points (N,D) such that every row is
    close to a chosen one; starts at a random row (seeded), then adds the row farthest from those chosen."""
    x = np.asarray(points, np.float32)
    n = len(x)
    if size >= n:
        return np.arange(n)
    if size < 1:
        raise ValueError(f"coreset size must be >= 1, got {size}")
    x2 = (x * x).sum(1)
    chosen = np.empty(size, np.int64)
    chosen[0] = np.random.default_rng(seed).integers(n)
    dist = np.full(n, np.inf, np.float32)
    for k in range(1, size + 1):
        c = x[chosen[k - 1]]
        dist = np.minimum(dist, np.maximum(x2 + float(c @ c) - 2.0 * (x @ c), 0.0))
        if k < size:
            chosen[k] = int(dist.argmax())
    return chosen


@dataclass
class NoveltyBank:
    bank: np.ndarray                      # M,D float32 patch latents of clean scenes
    threshold: float                      # distance that counts as novel (ratio 1.0)
    grid: tuple[int, int]                 # Hp,Wp patch grid of one observation
    meta: dict = field(default_factory=dict)   # provenance: backend, model, seeds, quantile, ...

    def __post_init__(self) -> None:
        self.bank = np.ascontiguousarray(self.bank, np.float32)
        if self.bank.ndim != 2 or len(self.bank) < 1:
            raise ValueError(f"bank must be M,D with M >= 1, got shape {self.bank.shape}")
        if not (np.isfinite(self.threshold) and self.threshold > 0):
            raise ValueError(f"threshold must be a positive number, got {self.threshold}")

    @property
    def dim(self) -> int:
        return int(self.bank.shape[1])

    def distances(self, patches: np.ndarray) -> np.ndarray:
        """patches: ...,D -> ... float32 nearest-bank distances."""
        patches = np.asarray(patches, np.float32)
        if patches.shape[-1] != self.dim:
            raise ValueError(f"patches have {patches.shape[-1]} dims, the bank {self.dim}")
        return nearest_distances(patches.reshape(-1, self.dim), self.bank).reshape(patches.shape[:-1])

    def ratio_map(self, patches: np.ndarray) -> np.ndarray:
        """patches: Hp,Wp,D -> Hp,Wp float32 distance / threshold (> 1: farther than clean scenes go)."""
        if patches.ndim != 3 or tuple(patches.shape[:2]) != tuple(self.grid):
            raise ValueError(f"patches must be {self.grid[0]},{self.grid[1]},D, got {patches.shape}")
        return (self.distances(patches) / self.threshold).astype(np.float32)

    def save(self, folder: Path) -> Path:
        from safetensors.numpy import save_file

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        save_file({"bank": self.bank}, str(folder / BANK_FILE))
        meta = {"format": FORMAT, "threshold": float(self.threshold), "grid": list(self.grid),
                "size": int(len(self.bank)), "dim": self.dim, **self.meta}
        (folder / BANK_META).write_text(json.dumps(meta, indent=1) + "\n")
        return folder / BANK_FILE

    @classmethod
    def load(cls, folder: Path) -> "NoveltyBank":
        from safetensors.numpy import load_file

        folder = Path(folder)
        meta = json.loads((folder / BANK_META).read_text())
        if meta.get("format") != FORMAT:
            raise ValueError(f"{folder / BANK_META}: format {meta.get('format')!r}, expected {FORMAT!r}")
        bank = load_file(str(folder / BANK_FILE))["bank"]
        rest = {k: v for k, v in meta.items() if k not in ("format", "threshold", "grid", "size", "dim")}
        return cls(bank=bank, threshold=float(meta["threshold"]), grid=tuple(meta["grid"]), meta=rest)


def has_bank(folder: Path | None) -> bool:
    return folder is not None and (Path(folder) / BANK_FILE).exists() and (Path(folder) / BANK_META).exists()
