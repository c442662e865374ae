"""Settings for every process, from the environment (prefix `REOI_`) or a `.env` file.

One class serves all six processes; each reads the fields it needs. `REOI_<SERVICE>_URL` points the
gateway at a service (one address may front several replicas).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from shared.constants import DEFAULT_PORTS, MAX_PLAN_STEPS, MAX_PLANS

REPO_ROOT = Path(__file__).resolve().parent.parent
SERVICE_NAMES = tuple(DEFAULT_PORTS)  # gateway + the five model services


def _url(name: str) -> str:
    return f"http://127.0.0.1:{DEFAULT_PORTS[name]}"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="REOI_", env_file=".env", extra="ignore")

    host: str = Field("127.0.0.1", description="interface a service binds to")
    port: int | None = Field(None, description="port a service binds to; default: the port of its REOI_<SERVICE>_URL (8000-8005)")
    log_level: str = Field(
        "info", description="log level of every process: debug, info, warning, error; `debug` also makes the `reoi` "
        "CLI print tracebacks")
    log_format: Literal["text", "json"] = Field(
        "text", description="log lines: text (time level service [request id] logger: message) or json (one "
        "object per line with the same fields, for a log shipper)")
    otel_exporter: Literal["none", "console", "otlp"] = Field(
        "none", description="OpenTelemetry tracing (needs the `otel` extra): none (off), console (spans printed "
        "to stdout) or otlp (OTLP/HTTP to otel_endpoint); spans per request and, in the gateway, per stage call")
    otel_endpoint: str | None = Field(
        None, description="otlp exporter: the collector's traces URL, e.g. http://collector:4318/v1/traces "
        "(default: the exporter's own, OTEL_EXPORTER_OTLP_TRACES_ENDPOINT or localhost:4318)")
    spec: str = Field(
        "kitchen", description="the task spec every process runs with: a name in specs/ (specs/<name>.yaml) or a "
        "YAML path; image size, action space, plan limits, labels and thresholds come from it")

    gateway_url: str = Field(_url("gateway"), description="where clients (`reoi bench --gateway`, tests) find the gateway")
    world_model_url: str = Field(_url("world_model"), description="gateway: the world_model service (one URL may front replicas)")
    segmentation_url: str = Field(_url("segmentation"), description="gateway: the segmentation service")
    inpainting_url: str = Field(_url("inpainting"), description="gateway: the inpainting service")
    depth_url: str = Field(_url("depth"), description="gateway: the depth service")
    verifier_url: str = Field(_url("verifier"), description="gateway: the verifier service")

    world_model_backend: str = Field("embedded", description="world_model backend: embedded or dino_wm (docs/BACKENDS.md)")
    world_model_checkpoint: Path = Field(
        REPO_ROOT / "checkpoints" / "world_model", description="embedded world model: checkpoint folder (config.json, "
        "model.safetensors, optional trust_region.*)")
    world_model_substep_m: float = Field(
        0.12, ge=0, description="embedded: split plan moves longer than this (metres) into sub-steps the model "
        "predicts in turn (services/world_model/model/substeps.py); 0: one model step per plan step")
    segmentation_backend: str = Field("opencv", description="segmentation backend: opencv or sam2")
    segmentation_prototypes: Path | None = Field(
        None, description="opencv segmentation and the plane depth backend: the colour-prototype JSON of the known "
        "classes (default: services/segmentation/backends/prototypes.json, the kitchen's; a spec names its own in "
        "its `settings:` section)")
    inpainting_backend: str = Field("opencv", description="inpainting backend: opencv (Telea) or learned (LaMa / diffusers)")
    depth_backend: str = Field(
        "embedded", description="depth backend: embedded, depth_anything, or plane (a top-down camera over a flat "
        "table: the spec's depth.plane heights per role, services/depth/README.md)")
    depth_checkpoint: Path = Field(REPO_ROOT / "checkpoints" / "depth", description="embedded depth network: checkpoint folder")
    verifier_backend: str = Field("geometric", description="verifier backend: geometric or openai (an OpenAI-compatible VLM)")
    # learned backends (docs/BACKENDS.md): model files come from local paths only, never a hub
    torch_device: str = Field("cpu", description="torch device of the torch backends (the embedded world model and depth "
                              "network, dino_wm, sam2, learned inpainting, depth_anything): cpu, cuda, cuda:1, ...")
    torch_dtype: Literal["float32", "bfloat16"] = Field(
        "float32", description="compute precision of the embedded world model's rollout and the embedded depth network: "
        "bfloat16 runs them under torch.autocast where the device computes it natively (AMX / AVX512-BF16 CPUs, "
        "bf16 CUDA cards; elsewhere float32, with a warning); outputs stay float32 / uint8. float32 by measurement (this "
        "AMX CPU, 1 thread, K=8 T=8): bfloat16 cuts the rollout's CPU 342 -> 223 ms and depth's 124 -> 99 ms, but "
        "moves frames by 0.6 grey levels on average (max 55) and plan verdicts: `reoi bench --trials 20`, world model "
        "in bfloat16, verification accuracy 0.91 -> 0.87, and over 30 more trials reoi executes 3 collisions instead of "
        "1; depth alone in bfloat16 0.91 -> 0.90 (docs/performance.md)")
    world_model_torch_dtype: Literal["float32", "bfloat16"] | None = Field(
        None, description="embedded world model: its own REOI_TORCH_DTYPE (default: REOI_TORCH_DTYPE)")
    depth_torch_dtype: Literal["float32", "bfloat16"] | None = Field(
        None, description="embedded depth network: its own REOI_TORCH_DTYPE (default: REOI_TORCH_DTYPE)")
    world_model_trust_pickle: Path | None = Field(
        None, description="dino_wm: the checkpoint folder whose pickled modules may be unpickled (must equal it)")
    world_model_dino_wm_src: Path | None = Field(None, description="dino_wm: local dino_wm checkout put on sys.path")
    world_model_dino_wm_epoch: int | None = Field(None, description="dino_wm: `checkpoints/model_<epoch>.pth`; default latest")
    world_model_dino_wm_stats: Path | None = Field(
        None, description="dino_wm: action/proprio stats JSON; default `<checkpoint>/norm_stats.json`")
    world_model_dinov2_path: Path | None = Field(
        None, description="dino_wm: local dinov2 checkout (hubconf.py) or torch-hub cache dir for the frozen encoder")
    world_model_dinov2_weights: Path | None = Field(
        None, description="dino_wm: DINOv2 state dict; default `<hub>/checkpoints/<name>_pretrain.pth`")
    segmentation_sam2_checkpoint: Path | None = Field(None, description="sam2: the .pt checkpoint")
    segmentation_sam2_config: str = Field(
        "configs/sam2.1/sam2.1_hiera_t.yaml", description="sam2: config name in the sam2 package, or a .yaml path")
    segmentation_detector_path: Path | None = Field(
        None, description="sam2: local transformers Grounding DINO folder; with it, text prompts give boxes (Grounded-SAM2)")
    segmentation_prompts: str | None = Field(
        None, description="sam2 with a detector: prompts used when a request has none ('. '-separated); default: the "
        "spec's label prompts (kitchen: 'robot arm. gripper. green pepper. pan. cutting board. stove. object.')")
    segmentation_box_threshold: float = Field(0.3, ge=0, le=1, description="sam2: detector box score threshold")
    segmentation_text_threshold: float = Field(0.25, ge=0, le=1, description="sam2: detector phrase threshold")
    inpainting_model_path: Path | None = Field(
        None, description="learned: a LaMa TorchScript file (.pt) or a local diffusers inpainting pipeline folder")
    inpainting_prompt: str = Field("", description="learned (diffusers): the text prompt of every fill")
    inpainting_work_size: int | None = Field(None, ge=8, description="learned: side images are filled at (LaMa 256, diffusers 512)")
    depth_anything_path: Path | None = Field(None, description="depth_anything: local transformers model folder")
    depth_anything_metric: bool = Field(False, description="depth_anything: the model outputs metres (metric fine-tune)")
    depth_near_m: float | None = Field(
        None, gt=0, description="depth_anything relative: depth of the nearest scene point, metres (default: the spec's "
        "depth.near_m; kitchen 0.8)")
    depth_far_m: float | None = Field(
        None, gt=0, description="depth_anything relative: depth of the farthest scene point, metres (default: the "
        "spec's depth.far_m; kitchen 1.6)")
    vlm_base_url: str | None = Field(None, description="verifier openai backend: the server's /v1 root URL")
    vlm_model: str | None = Field(None, description="verifier openai backend: model name sent in every request")
    vlm_api_key: SecretStr | None = Field(None, description="verifier openai backend: bearer key (env only, never logged)")
    vlm_timeout_s: float = Field(60.0, gt=0, description="verifier openai backend: per-attempt HTTP timeout")
    vlm_max_retries: int = Field(2, ge=0, description="verifier openai backend: retries on 429/5xx/connection errors")
    vlm_backoff_s: float = Field(0.5, ge=0, description="verifier openai backend: first retry wait, doubled each retry")

    torch_threads: int = Field(
        1, ge=1, description="intra-op threads per torch service process (1 measured best with six processes on two "
        "cores: K=8, T=8 at 1 thread 736 ms p50 and 1.77 answers/s for 8 robots; with 2 world-model threads 814 ms "
        "and 0.59/s; docs/performance.md); also every new thread's OpenMP default there (OMP_NUM_THREADS, unless set; "
        "services.openmp)")
    native_threads: int = Field(
        1, ge=1, description="threads of numpy's OpenBLAS and of OpenCV in every process (shared.native_threads; "
        "OpenCV's answers are the same at any count, OpenBLAS's sums may differ in the last bit on some CPUs). Their "
        "idle workers spin on shared cores: at 2 (the libraries' default here) they cost 41 ms of world-model CPU "
        "per K=8, T=8 request, 17 ms of segmentation's and 7 ms of the verifier's, for no time")
    malloc_mmap_threshold_mb: int = Field(
        64, ge=0, description="every process: allocations under this many MiB come from glibc's heap, which keeps up to "
        "4x that of freed memory for reuse (shared.malloc; 0: glibc's defaults, where each array of 128 KiB or more "
        "is mapped and page-faulted afresh). K=8, T=8 over HTTP, two interleaved pairs: 333.9 / 319.4 -> 317.5 / "
        "310.6 ms p50, CPU 560 / 533 -> 528 / 520 ms a request (depth's 91 / 82 -> 70 / 68 ms), resident memory "
        "1.09-1.13 -> 1.21-1.22 GiB. MALLOC_MMAP_THRESHOLD_ or "
        "MALLOC_TRIM_THRESHOLD_ in the environment win")
    world_model_torch_threads: int | None = Field(
        None, ge=1, description="intra-op threads of the world-model process (default: REOI_TORCH_THREADS); its "
        "rollout is the one stage the gateway waits on alone, so it may use every core")
    world_model_alone_threads: int | None = Field(
        2, ge=1, description="world model: intra-op threads of a rollout batch of world_model_alone_min_frames or "
        "more frames that runs while no other request waits in its batcher (per call; the frames are bit for bit the "
        "same at any thread count); used only where it is above the process's own threads "
        "(REOI_WORLD_MODEL_TORCH_THREADS, else REOI_TORCH_THREADS), so 1 turns it off. 2 by measurement on this "
        "2-core machine, idle: K=32, T=32 5.9 s against 7.1 s at 1. A batch the embedded backend rolls out in row "
        "parts (REOI_WORLD_MODEL_ROW_THREADS) gets none: the parts use the cores better (K=32, T=32 4.8 against 6.1 s)")
    world_model_alone_min_frames: int = Field(
        256, ge=1, description="world model: the smallest rollout batch (plans x steps) that gets "
        "world_model_alone_threads. 256 = a K=32, T=32 request's chunk of 8 plans; K=8, T=8 (64 frames) stays on "
        "one thread, where the second bought no time (idle: p50 695 against 708 ms, the rollout 378 ms against "
        "392 ms of CPU at one) and cost 150 ms of CPU per request")
    world_model_row_threads: int = Field(
        2, ge=1, description="embedded world model on the CPU: threads that roll out parts of one batch's plans side "
        "by side, each at one intra-op thread (parts of at least 4 plans and 16 frames; several requests are cut "
        "between requests), once a check on load has found the parts' frames equal to the whole batch's on this "
        "CPU; 1 turns it off. 2 by measurement on this 2-core machine: a K=8, T=8 rollout 402 -> 219 ms of wall "
        "time for 402 -> 419 ms of CPU. A batch it splits gets no world_model_alone_threads")
    world_model_decode_chunk: int = Field(
        32, ge=0, description="embedded world model: predicted frames decoded at a time: passes of this many to twice as many (0: all at once); the same "
        "frames, and on the CPU cache-sized passes are faster (1024 frames: 3.4 s at once, 2.6 s in passes of 32)")
    depth_chunk_images: int = Field(
        32, ge=0, description="embedded depth: images per forward pass inside one call: this many to twice as many (0: all at once); the same "
        "depth, and on the CPU cache-sized passes are faster (1024 frames: 13.0 s at once, 5.7 s in passes of 32)")
    depth_pass_threads: int = Field(
        2, ge=1, description="embedded depth on the CPU: threads that run one call's passes (depth_chunk_images) side "
        "by side, each at REOI_TORCH_THREADS intra-op threads (the same passes, so the same depth); 1 turns it off. 2 "
        "by measurement on this 2-core machine (docs/performance.md)")
    world_model_max_batch: int = Field(
        64, ge=1, description="world model: most plans in one batch of rollouts merged across requests (dynamic "
        "batching; a larger request runs alone)")
    world_model_max_wait_ms: float | None = Field(
        None, ge=0, description="world model: how long a rollout waits for other requests to share its batch (while "
        "a batch runs, arriving requests queue for the next one anyway); unset: 2 ms on a CUDA device, 0 on the CPU, "
        "where a merged batch costs the same CPU per plan and the wait only adds to a lone robot's latency")
    depth_max_batch: int = Field(
        256, ge=1, description="depth: most images in one forward pass merged across requests (dynamic batching; a "
        "larger request runs alone)")
    depth_max_wait_ms: float | None = Field(
        None, ge=0, description="depth: how long a request waits for other requests to share its forward pass; "
        "unset: 2 ms on a CUDA device, 0 on the CPU (as world_model_max_wait_ms)")
    gateway_plan_chunk: int = Field(
        8, ge=0, description="gateway: roll the K plans out in chunks of at least this many (never under 8 plans or "
        "16 frames, from which the stages' rows are bit for bit stable), segmenting, depth-estimating and compositing "
        "chunk i while chunk i+1 is rolled out (gateway.pipeline; the same frames and verdicts); fewer than two "
        "chunks' worth of plans, and requests without proprio, go in one batch; 0: never chunked")
    stage_timeout_s: float = Field(20.0, gt=0, description="gateway: per-call timeout to a stage (raise it above a VLM's worst case)")
    stage_encoding: Literal["binary", "json"] = Field(
        "binary", description="gateway: body of its calls to the stages; binary = a JSON header plus the raw tensor "
        "bytes (application/vnd.reoi.tensors, shared.wire), json = tensors as base64 (every service accepts both)")
    max_body_mb: float = Field(64.0, gt=0, description="requests larger than this get 413, counted on the stream "
                               "(chunked bodies too)")
    distractor_frame_k: int = Field(5, ge=1, description="safety-check frame compared with frame 0 (paper: 5th)")
    reoi_observed_obstacles: bool = Field(
        True, description="reoi: the observation's unflagged `object` instances also go to the verifier as static "
        "obstacles (a missed distractor fades in the predictions)")
    reoi_novelty: bool = Field(
        True, description="reoi: ask the world model for the observation's patch-novelty map (its clean-scene bank, "
        "`reoi train novelty-bank`) and pass it to the verifier's distractor identification; false or no bank shipped: "
        "persistence cues only")
    record_dir: Path = Field(REPO_ROOT / "out" / "decisions", description="gateway: folder of the record of every answer, one `decisions-YYYY-MM-DD.jsonl` per UTC day")
    api_keys_file: Path = Field(
        REPO_ROOT / "out" / "secrets" / "api_keys", description="gateway: robot API keys, one `name:sha256-hex` per "
        "line (only hashes; `reoi keys add NAME` appends one); /v1/* need `Authorization: Bearer <key>`")
    service_token_file: Path = Field(
        REPO_ROOT / "out" / "secrets" / "service_token", description="the internal service token (clear, mode 0600; "
        "`reoi keys init` creates it): every stage route needs it, and only the gateway holds it")
    open_ops_endpoints: bool = Field(
        False, description="serve /docs, /openapi.json and /metrics without credentials (/healthz and /readyz are "
        "always open)")

    # limits before work, admission control, deadlines, breakers, plausibility (issue 13)
    gateway_max_body_mb: float = Field(
        8.0, gt=0, description="gateway: robot requests larger than this (or max_body_mb) get 413, counted on the "
        "stream (chunked bodies too); a robot request is one small image and K x T actions")
    max_image_pixels: int = Field(
        4_194_304, ge=1, description="images whose PNG/JPEG header declares more pixels (width x height) get 422 "
        "before they are decoded; a camera frame up to this size, at any aspect ratio, is brought once to the "
        "spec's camera size (cropped or letterboxed as the spec says, antialiased)")
    max_answer_mb: float = Field(
        128.0, gt=0, description="gateway: a stage answer larger than this is not read further and fails the stage")
    max_batch_images: int = Field(
        MAX_PLANS * MAX_PLAN_STEPS, ge=1, description="segmentation, inpainting, depth: most images (N) in one request")
    max_rollout_frames: int = Field(
        MAX_PLANS * MAX_PLAN_STEPS, ge=1, description="world model and verifier: most plans x steps (K x T) in one "
        "request")
    max_in_flight: int = Field(
        4, ge=1, description="stage services: requests worked on at once; more wait in the queue")
    max_queue: int = Field(
        32, ge=0, description="stage services: requests waiting for a slot; beyond it 503 with Retry-After at once")
    gateway_max_in_flight: int = Field(
        2, ge=1, description="gateway: /v1 requests worked on at once (the stages serve about 1.1 requests/s for "
        "K=8, T=8 on two cores; more at once only queues inside the stages)")
    gateway_max_queue: int = Field(
        2, ge=0, description="gateway: /v1 requests waiting for a slot; beyond it 503 with Retry-After at once, so "
        "an admitted request finishes well inside its deadline")
    retry_after_s: int = Field(1, ge=0, description="Retry-After (seconds) of a 503 answered by admission control")
    default_deadline_ms: float = Field(
        60_000, gt=0, description="a request's time budget (ms) when neither the body's `deadline_ms` nor the "
        "X-Request-Deadline header (remaining ms) sets one; the gateway passes what is left to every stage")
    breaker_failures: int = Field(
        3, ge=1, description="gateway: consecutive failures or timeouts of a stage that open its circuit breaker")
    breaker_open_s: float = Field(
        10.0, gt=0, description="gateway: how long an open breaker escalates at once before one half-open probe")
    readiness_cache_s: float = Field(
        2.0, ge=0, description="gateway: its /readyz re-asks the stages' /readyz at most this often (seconds)")
    depth_min_m: float = Field(
        0.05, ge=0, description="gateway: a depth answer below this (metres) is implausible and escalates")
    depth_max_m: float = Field(
        20.0, gt=0, description="gateway: a depth answer above this (metres) is implausible and escalates")
    min_frame_std: float = Field(
        0.5, ge=0, description="gateway: a predicted frame whose pixel standard deviation is below "
        "this (a blank image) is implausible and escalates")

    @field_validator("gateway_url", "world_model_url", "segmentation_url", "inpainting_url", "depth_url", "verifier_url")
    @classmethod
    def _strip_slash(cls, value: str) -> str:
        if not value.startswith(("http://", "https://")):
            raise ValueError(f"must be an http(s) URL, got {value!r}")
        return value.rstrip("/")

    @model_validator(mode="after")
    def _spec_defaults(self) -> "Settings":
        """The spec's `settings:` section (shared.spec.SPEC_SETTINGS) fills the fields the environment, a .env
        file or the caller left unset; relative paths are the repository's (REPO_ROOT). A spec that does not load
        is left to `spec_of`, which names the file and the field where the process needs it."""
        from pydantic import TypeAdapter

        from shared.spec import SpecError, load_spec

        try:
            given = load_spec(self.spec).settings
        except SpecError:
            return self
        for name, value in given.items():
            if name in self.model_fields_set:
                continue
            field = type(self).model_fields[name]
            value = TypeAdapter(field.annotation).validate_python(value)
            if isinstance(value, Path) and not value.is_absolute():
                value = REPO_ROOT / value
            setattr(self, name, value)
            self.model_fields_set.discard(name)   # still a default: a copy of these settings takes the spec's again
        return self

    @model_validator(mode="after")
    def _depth_range(self) -> "Settings":
        if self.depth_min_m >= self.depth_max_m:
            raise ValueError(f"depth_min_m ({self.depth_min_m}) must be below depth_max_m ({self.depth_max_m})")
        return self

    def url_of(self, service: str) -> str:
        return getattr(self, f"{service}_url")

    def port_of(self, service: str) -> int:
        return self.port if self.port is not None else DEFAULT_PORTS[service]


@lru_cache
def get_settings() -> Settings:
    return Settings()
