"""The world model's trust region (Knuth et al. 2021, as the ReOI paper's TrustRegion baseline). numpy only.

Input space. A point is an (observation, plan) pair, embedded as
    z = [ PCA_k(obs_latent) / s_obs , (plan01 - plan_mean) / s_plan ] / sqrt(2)        (k + T*4 dims)
  obs_latent: P,D latent of the observation (the world model's encoder), flattened, projected on the
  top-k principal axes of the training points; plan01: T,A plan scaled to [0, 1] by the action bounds
  the region was built with (stored with it; regions from before that field: the kitchen spec's).
  s_obs, s_plan: RMS distance of the training points' block to its mean, so each block has unit RMS
  spread and the whole embedding unit RMS radius (the scale on which the paper's r0 = 0.1 is read).
Error. e(x) = || predicted latent trajectory - encoded true latent trajectory ||_2 (Frobenius over T,P,D).
The Lipschitz constant is estimated on the normalised error e / threshold, so "L < 1" reads as: one
unit of input spread changes the error by less than the acceptance threshold. Bounds are reported
in raw error units.

Construction (`fit_trust_region`, Knuth's Algorithm 2 with a data-based Lipschitz estimate):
  1. keep the training points whose error is < threshold (a percentile of the training errors);
  2. T_r = union of r-balls about the kept points; L(r) = max |e_i - e_j| / (threshold * |z_i - z_j|)
     over kept pairs with |z_i - z_j| <= 2r (their balls overlap, so the segment lies in T_r);
     L(r) never decreases as r grows;
  3. from r0, grow r <- r * growth while L(r) < max_lipschitz and r <= max_radius;
  4. bound eps = L * b_T + e_T, with dispersion b_T = r (every point of T_r is within r of a kept
     point) and e_T = the largest kept training error.

    region = fit_trust_region(z, errors, threshold)        # z: N,E float; errors: N
    dist = region.distances(region.embed(obs_latent, plans))  # -> B distances
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from shared.spec import load_spec

REGION_FILE = "trust_region.safetensors"
INFO_FILE = "trust_region.json"
R0 = 0.1              # initial ball radius (the paper's r0)
GROWTH = 1.25         # r <- r * GROWTH per expansion step
MAX_LIPSCHITZ = 1.0   # expansion stops before the estimate reaches this (the paper: "< 1")
MAX_RADIUS = 1.0      # ... or before r exceeds the embedding's RMS radius
PCA_DIMS = 16         # k: principal axes of the observation latent kept


@dataclass
class Embedding:
    """PCA of flattened obs latents + plan normalisation; arrays are float32."""

    mean: np.ndarray        # P*D: latent mean
    components: np.ndarray  # k,P*D: principal axes (rows)
    obs_scale: float        # s_obs
    plan_mean: np.ndarray   # T*4: mean of plan01 over training points
    plan_scale: float       # s_plan
    horizon: int            # T the plans are embedded at (shorter/longer plans are padded/cut)
    action_low: tuple[float, ...] | None = None    # A: the bounds plan01 is scaled by (None: the kitchen spec's)
    action_high: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.action_low is None or self.action_high is None:
            kitchen = load_spec("kitchen").action       # what every region before these fields was built with
            self.action_low, self.action_high = kitchen.low, kitchen.high
        self.action_low, self.action_high = tuple(self.action_low), tuple(self.action_high)

    def plan_block(self, plans: np.ndarray) -> np.ndarray:
        """plans: B,T',4 -> B,T*4 normalised plan coordinates (pads with the last action, cuts extra steps)."""
        plans = np.asarray(plans, np.float64)
        if plans.shape[1] < self.horizon:
            pad = np.repeat(plans[:, -1:], self.horizon - plans.shape[1], axis=1)
            plans = np.concatenate([plans, pad], 1)
        low, high = np.asarray(self.action_low), np.asarray(self.action_high)
        p01 = ((plans[:, : self.horizon] - low) / (high - low)).reshape(len(plans), -1)
        return (p01 - self.plan_mean) / self.plan_scale

    def obs_block(self, obs_latents: np.ndarray) -> np.ndarray:
        """obs_latents: N,P,D (or N,P*D) -> N,k."""
        flat = np.asarray(obs_latents, np.float64).reshape(len(obs_latents), -1)
        return (flat - self.mean) @ self.components.T / self.obs_scale

    def embed(self, obs_latents: np.ndarray, plans: np.ndarray) -> np.ndarray:
        """obs_latents: N,P,D and plans: N,T,4 (or one obs latent P,D shared by B plans) -> N,k+T*4 float64."""
        obs_latents = np.asarray(obs_latents)
        if obs_latents.ndim == 2:
            obs_latents = np.broadcast_to(obs_latents[None], (len(plans), *obs_latents.shape))
        return np.concatenate([self.obs_block(obs_latents), self.plan_block(plans)], 1) / np.sqrt(2.0)


def fit_embedding(obs_latents: np.ndarray, plans: np.ndarray, k: int = PCA_DIMS,
                  low: tuple[float, ...] | None = None, high: tuple[float, ...] | None = None) -> Embedding:
    """obs_latents: N,P,D, plans: N,T,A training points, the action bounds (default: the kitchen spec's)
    -> the Embedding (PCA by SVD)."""
    if low is None or high is None:
        kitchen = load_spec("kitchen").action
        low, high = kitchen.low, kitchen.high
    flat = np.asarray(obs_latents, np.float64).reshape(len(obs_latents), -1)
    mean = flat.mean(0)
    _, _, vt = np.linalg.svd(flat - mean, full_matrices=False)
    comps = vt[: min(k, len(vt))]
    proj = (flat - mean) @ comps.T
    obs_scale = float(np.sqrt((proj**2).sum(1).mean())) or 1.0
    horizon = plans.shape[1]
    p01 = ((np.asarray(plans, np.float64) - np.asarray(low)) / (np.asarray(high) - np.asarray(low))).reshape(len(plans), -1)
    plan_mean = p01.mean(0)
    plan_scale = float(np.sqrt(((p01 - plan_mean) ** 2).sum(1).mean())) or 1.0
    return Embedding(mean.astype(np.float32), comps.astype(np.float32), obs_scale, plan_mean.astype(np.float32),
                     plan_scale, horizon, tuple(low), tuple(high))


def lipschitz_estimate(z: np.ndarray, err: np.ndarray, radius: float, chunk: int = 512) -> tuple[float, int]:
    """z: M,E kept points, err: M normalised errors -> (max slope over pairs with 0 < |dz| <= 2*radius, pairs seen)."""
    best, pairs = 0.0, 0
    for s in range(0, len(z), chunk):
        d = np.sqrt(np.maximum(((z[s : s + chunk, None] - z[None]) ** 2).sum(-1), 0.0))  # c,M
        idx = np.arange(s, min(s + chunk, len(z)))
        near = (d <= 2 * radius) & (d > 0) & (np.arange(len(z))[None] > idx[:, None])  # each pair once
        if near.any():
            slopes = np.abs(err[idx, None] - err[None])[near] / d[near]
            best, pairs = max(best, float(slopes.max())), pairs + int(near.sum())
    return best, pairs


@dataclass
class GrowthStep:
    radius: float
    lipschitz: float
    pairs: int


@dataclass
class TrustRegion:
    points: np.ndarray      # M,E float32: kept training points (embedded)
    errors: np.ndarray      # M float32: their raw errors
    radius: float           # r
    lipschitz: float        # L at r (normalised error units)
    threshold: float        # error acceptance threshold (raw units)
    embedding: Embedding | None = None
    history: list[GrowthStep] = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @property
    def dispersion(self) -> float:
        return self.radius

    @property
    def max_error(self) -> float:
        return float(self.errors.max()) if len(self.errors) else 0.0

    @property
    def error_bound(self) -> float:
        """eps = L * b_T + e_T in raw error units (L is per threshold of error)."""
        return self.lipschitz * self.dispersion * self.threshold + self.max_error

    def distances(self, z: np.ndarray) -> np.ndarray:
        """z: B,E embedded queries -> B distances to the nearest kept point."""
        z = np.asarray(z, np.float64)
        d2 = (z**2).sum(1)[:, None] - 2 * z @ self.points.T.astype(np.float64) + (self.points.astype(np.float64) ** 2).sum(1)[None]
        return np.sqrt(np.maximum(d2.min(1), 0.0))

    def check(self, obs_latent: np.ndarray, plans: np.ndarray) -> list[tuple[bool, float]]:
        """obs_latent: P,D, plans: B,T,4 -> per plan (in_region, distance)."""
        if self.embedding is None:
            raise ValueError("this trust region has no embedding")
        d = self.distances(self.embedding.embed(obs_latent, plans))
        return [(bool(x <= self.radius), float(x)) for x in d]

    def summary(self) -> dict:
        return {"radius": self.radius, "lipschitz": self.lipschitz, "threshold": self.threshold,
                "dispersion": self.dispersion, "max_error": self.max_error, "error_bound": self.error_bound,
                "points": int(len(self.points)), "history": [asdict(h) for h in self.history], **self.info}


def fit_trust_region(z: np.ndarray, errors: np.ndarray, threshold: float, r0: float = R0, growth: float = GROWTH,
                     max_lipschitz: float = MAX_LIPSCHITZ, max_radius: float = MAX_RADIUS,
                     embedding: Embedding | None = None) -> TrustRegion:
    """z: N,E embedded training points, errors: N raw errors -> the grown TrustRegion (Algorithm 2)."""
    if threshold <= 0 or r0 <= 0 or growth <= 1:
        raise ValueError("need threshold > 0, r0 > 0 and growth > 1")
    keep = np.asarray(errors) < threshold
    if not keep.any():
        raise ValueError(f"no training point has an error under the threshold {threshold:g}")
    kz, ke = np.asarray(z, np.float64)[keep], np.asarray(errors, np.float64)[keep]
    norm = ke / threshold
    lip, pairs = lipschitz_estimate(kz, norm, r0)
    history = [GrowthStep(r0, lip, pairs)]
    radius = r0
    while True:
        nxt = radius * growth
        if nxt > max_radius:
            break
        lip_next, pairs = lipschitz_estimate(kz, norm, nxt)
        history.append(GrowthStep(nxt, lip_next, pairs))
        if lip_next >= max_lipschitz:
            break
        radius, lip = nxt, lip_next
    return TrustRegion(kz.astype(np.float32), ke.astype(np.float32), radius, lip, float(threshold), embedding, history)


# ---- storage: safetensors arrays + json scalars (never pickles) ------------------------------------


def save_trust_region(region: TrustRegion, folder: Path) -> tuple[Path, Path]:
    from safetensors.numpy import save_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    e = region.embedding
    arrays = {"points": region.points, "errors": region.errors}
    meta = region.summary()
    if e is not None:
        arrays.update(latent_mean=e.mean, components=e.components, plan_mean=e.plan_mean)
        meta["embedding"] = {"obs_scale": e.obs_scale, "plan_scale": e.plan_scale, "horizon": e.horizon,
                             "pca_dims": int(len(e.components)), "action_low": list(e.action_low),
                             "action_high": list(e.action_high)}
    arrays = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in arrays.items()}
    save_file(arrays, str(folder / REGION_FILE), metadata={"format": "reoi-trust-region/1"})
    (folder / INFO_FILE).write_text(json.dumps(meta, indent=1) + "\n")
    return folder / REGION_FILE, folder / INFO_FILE


def load_trust_region(folder: Path) -> TrustRegion:
    """The region stored in `folder` (FileNotFoundError naming the file if absent)."""
    from safetensors.numpy import load_file

    folder = Path(folder)
    if not (folder / REGION_FILE).exists() or not (folder / INFO_FILE).exists():
        raise FileNotFoundError(f"no trust region in {folder} (build one: `reoi train trust-region`)")
    arrays = load_file(str(folder / REGION_FILE))
    meta = json.loads((folder / INFO_FILE).read_text())
    emb = None
    if "embedding" in meta:
        m = meta["embedding"]
        emb = Embedding(arrays["latent_mean"], arrays["components"], m["obs_scale"], arrays["plan_mean"],
                        m["plan_scale"], m["horizon"], m.get("action_low"), m.get("action_high"))
    history = [GrowthStep(**h) for h in meta.get("history", [])]
    extra = {k: v for k, v in meta.items() if k not in TrustRegion.__dataclass_fields__ and k not in (
        "dispersion", "max_error", "error_bound", "points", "embedding")}
    return TrustRegion(arrays["points"], arrays["errors"], meta["radius"], meta["lipschitz"], meta["threshold"],
                       emb, history, extra)
