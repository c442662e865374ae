"""Settings for every process, from the environment (prefix `REOI_`) or a `.env` file.

One class serves all six processes; each reads the fields it needs. `REOI_<SERVICE>_URL` points the
gateway at a service (one address may front several replicas).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from shared.constants import DEFAULT_PORTS

REPO_ROOT = Path(__file__).resolve().parent.parent
SERVICE_NAMES = tuple(DEFAULT_PORTS)  # gateway + the five model services


def _url(name: str) -> str:
    return f"http://127.0.0.1:{DEFAULT_PORTS[name]}"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="REOI_", env_file=".env", extra="ignore")

    host: str = Field("127.0.0.1", description="interface a service binds to")
    port: int | None = Field(None, description="port a service binds to; default: its DEFAULT_PORTS entry")
    log_level: str = "info"

    gateway_url: str = _url("gateway")
    world_model_url: str = _url("world_model")
    segmentation_url: str = _url("segmentation")
    inpainting_url: str = _url("inpainting")
    depth_url: str = _url("depth")
    verifier_url: str = _url("verifier")

    world_model_backend: str = "embedded"
    world_model_checkpoint: Path = REPO_ROOT / "checkpoints" / "world_model"
    world_model_substep_m: float = Field(
        0.12, ge=0, description="embedded: split plan moves longer than this (metres) into sub-steps the model "
        "predicts in turn (services/world_model/model/substeps.py); 0: one model step per plan step")
    segmentation_backend: str = "opencv"
    inpainting_backend: str = "opencv"
    depth_backend: str = "embedded"
    depth_checkpoint: Path = REPO_ROOT / "checkpoints" / "depth"
    verifier_backend: str = "geometric"
    # learned backends (docs/BACKENDS.md): model files come from local paths only, never a hub
    torch_device: str = Field("cpu", description="torch device of the learned backends: cpu, cuda, cuda:1, ...")
    world_model_trust_pickle: Path | None = Field(
        None, description="dino_wm: the checkpoint folder whose pickled modules may be unpickled (must equal it)")
    world_model_dino_wm_src: Path | None = Field(None, description="dino_wm: local dino_wm checkout put on sys.path")
    world_model_dino_wm_epoch: int | None = Field(None, description="dino_wm: checkpoints/model_<epoch>.pth; default latest")
    world_model_dino_wm_stats: Path | None = Field(
        None, description="dino_wm: action/proprio stats JSON; default <checkpoint>/norm_stats.json")
    world_model_dinov2_path: Path | None = Field(
        None, description="dino_wm: local dinov2 checkout (hubconf.py) or torch-hub cache dir for the frozen encoder")
    world_model_dinov2_weights: Path | None = Field(
        None, description="dino_wm: DINOv2 state dict; default <hub>/checkpoints/<name>_pretrain.pth")
    segmentation_sam2_checkpoint: Path | None = Field(None, description="sam2: the .pt checkpoint")
    segmentation_sam2_config: str = Field(
        "configs/sam2.1/sam2.1_hiera_t.yaml", description="sam2: config name in the sam2 package, or a .yaml path")
    segmentation_detector_path: Path | None = Field(
        None, description="sam2: local transformers Grounding DINO folder; with it, text prompts give boxes (Grounded-SAM2)")
    segmentation_prompts: str = Field(
        "robot arm. gripper. green pepper. pan. cutting board. stove. object.",
        description="sam2 with a detector: prompts used when a request has none ('. '-separated)")
    segmentation_box_threshold: float = Field(0.3, ge=0, le=1, description="sam2: detector box score threshold")
    segmentation_text_threshold: float = Field(0.25, ge=0, le=1, description="sam2: detector phrase threshold")
    inpainting_model_path: Path | None = Field(
        None, description="learned: a LaMa TorchScript file (.pt) or a local diffusers inpainting pipeline folder")
    inpainting_prompt: str = Field("", description="learned (diffusers): the text prompt of every fill")
    inpainting_work_size: int | None = Field(None, ge=8, description="learned: side images are filled at (LaMa 256, diffusers 512)")
    depth_anything_path: Path | None = Field(None, description="depth_anything: local transformers model folder")
    depth_anything_metric: bool = Field(False, description="depth_anything: the model outputs metres (metric fine-tune)")
    depth_near_m: float = Field(0.8, gt=0, description="depth_anything relative: depth of the nearest scene point")
    depth_far_m: float = Field(1.6, gt=0, description="depth_anything relative: depth of the farthest scene point")
    vlm_base_url: str | None = Field(None, description="verifier openai backend: the server's /v1 root URL")
    vlm_model: str | None = Field(None, description="verifier openai backend: model name sent in every request")
    vlm_api_key: SecretStr | None = Field(None, description="verifier openai backend: bearer key (env only, never logged)")
    vlm_timeout_s: float = Field(60.0, gt=0, description="verifier openai backend: per-attempt HTTP timeout")
    vlm_max_retries: int = Field(2, ge=0, description="verifier openai backend: retries on 429/5xx/connection errors")
    vlm_backoff_s: float = Field(0.5, ge=0, description="verifier openai backend: first retry wait, doubled each retry")

    torch_threads: int = Field(1, ge=1, description="intra-op threads per torch service process")
    world_model_torch_threads: int | None = Field(
        None, ge=1, description="intra-op threads of the world-model process (default: torch_threads); its "
        "rollout is the one stage the gateway waits on alone, so it may use every core")
    stage_timeout_s: float = Field(20.0, gt=0, description="gateway: per-call timeout to a stage")
    max_body_mb: float = Field(64.0, gt=0, description="requests larger than this get 413")
    distractor_frame_k: int = Field(5, ge=1, description="safety-check frame compared with frame 0 (paper: 5th)")
    reoi_observed_obstacles: bool = Field(
        True, description="reoi: the observation's unflagged `object` instances also go to the verifier as static "
        "obstacles (a missed distractor fades in the predictions)")
    reoi_novelty: bool = Field(
        True, description="reoi: ask the world model for the observation's patch-novelty map (its clean-scene bank, "
        "`reoi train novelty-bank`) and pass it to the verifier's distractor identification; false or no bank shipped: "
        "persistence cues only")
    record_dir: Path = Field(REPO_ROOT / "out" / "decisions", description="gateway: JSONL record of every answer")

    @field_validator("gateway_url", "world_model_url", "segmentation_url", "inpainting_url", "depth_url", "verifier_url")
    @classmethod
    def _strip_slash(cls, value: str) -> str:
        if not value.startswith(("http://", "https://")):
            raise ValueError(f"must be an http(s) URL, got {value!r}")
        return value.rstrip("/")

    def url_of(self, service: str) -> str:
        return getattr(self, f"{service}_url")

    def port_of(self, service: str) -> int:
        return self.port if self.port is not None else DEFAULT_PORTS[service]


@lru_cache
def get_settings() -> Settings:
    return Settings()
