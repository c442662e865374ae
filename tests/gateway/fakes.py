"""A tiny synthetic world for the gateway's unit tests (no models): a grey table, one brown box
(the novel distractor) and a dark gripper square. Colours identify everything, so each fake stage
is a few lines of numpy.

Depth convention as the contract: larger is farther. Table 1.0, box 0.8, gripper `gripper_depth`.
"""

from __future__ import annotations

import numpy as np

from shared.client import StageError
from shared.constants import IMAGE_SIZE
from shared.contracts import (
    DepthResponse, DistractorResponse, DistractorScore, InpaintResponse, Instance, PlanVerdict, Readiness,
    RolloutResponse, SegmentResponse, ServiceInfo, TrustResult, VerifyResponse,
)
from shared.spec import load_spec
from shared.tensors import encode_array, encode_png

S = IMAGE_SIZE
TABLE, BOX, GRIPPER = (200, 200, 200), (190, 150, 100), (40, 40, 40)
BOX_SLICE = (slice(20, 32), slice(20, 32))


def scene() -> np.ndarray:
    """-> the observation: S,S,3 uint8 with the box."""
    image = np.full((S, S, 3), TABLE, np.uint8)
    image[BOX_SLICE] = BOX
    return image


def observation_png() -> str:
    return encode_png(scene())


def _is(images: np.ndarray, colour) -> np.ndarray:
    return np.all(images == np.asarray(colour, np.uint8), axis=-1)


class FakeStages:
    """Rollout: the box vanishes (a novel distractor) and a gripper square moves along x at row 24."""

    name = "fake"
    model = None

    def __init__(self, gripper_depth: float = 0.5, fail: str | None = None, box_vanishes: bool = True):
        self.gripper_depth = gripper_depth
        self.fail = fail
        self.box_vanishes = box_vanishes
        self.calls: list[tuple[str, object]] = []

    def _enter(self, stage: str, request) -> None:
        self.calls.append((stage, request))
        if self.fail == stage:
            raise StageError(stage, "boom")

    async def rollout(self, request):
        self._enter("world_model", request)
        start = request.observations.to_numpy()[-1]
        plans = request.plans.to_numpy()
        b, t = plans.shape[:2]
        frames = np.broadcast_to(start, (b, t, *start.shape)).copy()   # at the size it was given
        if self.box_vanishes:
            frames[_is(frames, BOX)] = TABLE
        for i in range(b):
            for j in range(t):
                col = 4 + 6 * j
                frames[i, j, 22:28, col:col + 6] = GRIPPER
        trust = None
        if request.return_trust:  # plan 0 is outside the trust region
            trust = [TrustResult(in_region=i > 0, distance=0.2 if i == 0 else 0.05, radius=0.1, error_bound=1.0)
                     for i in range(b)]
        return RolloutResponse(frames=encode_array(frames), trust=trust, model="fake")

    async def segment(self, request):
        self._enter("segmentation", request)
        images = request.images.to_numpy()
        id_maps = np.zeros(images.shape[:3], np.int32)
        id_maps[_is(images, BOX)] = 1
        id_maps[_is(images, GRIPPER)] = 2
        instances = []
        for m in id_maps:
            listed = []
            for i, label in ((1, "object"), (2, "robot")):
                ys, xs = np.nonzero(m == i)
                if len(ys):
                    bbox = [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]
                    listed.append(Instance(id=i, label=label, name=label, score=1.0, bbox=bbox, area=len(ys)))
            instances.append(listed)
        overlays = [encode_png(im) for im in images] if request.return_overlay else None
        return SegmentResponse(id_maps=encode_array(id_maps), instances=instances, overlays=overlays, backend="fake")

    async def inpaint(self, request):
        self._enter("inpainting", request)
        images = request.images.to_numpy().copy()
        images[request.masks.to_numpy() > 0] = TABLE
        return InpaintResponse(images=encode_array(images), backend="fake")

    async def depth(self, request):
        self._enter("depth", request)
        images = request.images.to_numpy()
        depth = np.ones(images.shape[:3], np.float32)
        depth[_is(images, BOX)] = 0.8
        depth[_is(images, GRIPPER)] = self.gripper_depth
        return DepthResponse(depth=encode_array(depth), backend="fake")

    async def distractors(self, request):
        self._enter("verifier", request)
        id_map, frame_k = request.id_map.to_numpy(), request.frame_k.to_numpy()
        frame0 = request.frame0.to_numpy()
        scores = []
        for inst in request.instances:
            region = id_map == inst.id
            changed = float(np.mean(np.any(frame0[region] != frame_k[region], axis=-1)))
            scores.append(DistractorScore(id=inst.id, score=changed, flagged=changed > 0.5 and inst.label == "object"))
        return DistractorResponse(distractor_ids=[s.id for s in scores if s.flagged], scores=scores, backend="fake")

    async def verify(self, request):
        self._enter("verifier", request)
        k = request.id_maps.shape[0]
        verdicts = [PlanVerdict(index=i, status="safe", reason="clear", score=1.0 - 0.1 * i) for i in range(k)]
        return VerifyResponse(decision="execute", selected=0, reason="plan 0 is best", verdicts=verdicts, backend="fake")

    async def readiness(self):
        return {s: Readiness(service=s, ready=True, backend="fake") for s in ("world_model", "verifier")}

    async def stage_infos(self):
        """Every fake stage runs with `self.specs[service]` (a SpecInfo) if set, else the kitchen spec."""
        kitchen = load_spec("kitchen").info()
        return {s: ServiceInfo(service=s, ready=True, backend="fake", model_name=f"fake-{s}", model_version="1",
                               inputs=[], outputs=[], spec=getattr(self, "specs", {}).get(s, kitchen))
                for s in ("world_model", "verifier")}

    def requests(self, stage: str) -> list:
        return [r for s, r in self.calls if s == stage]


def stage_routes(fake: FakeStages) -> dict:
    """Each stage endpoint's path -> (its request model, the fake's method answering it)."""
    from shared.contracts import DepthRequest, DistractorRequest, InpaintRequest, RolloutRequest, SegmentRequest, VerifyRequest

    return {
        "/v1/rollout": (RolloutRequest, fake.rollout), "/v1/segment": (SegmentRequest, fake.segment),
        "/v1/inpaint": (InpaintRequest, fake.inpaint), "/v1/depth": (DepthRequest, fake.depth),
        "/v1/distractors": (DistractorRequest, fake.distractors), "/v1/verify": (VerifyRequest, fake.verify),
    }


def read_body(model, content: bytes, content_type: str | None):
    """A stage request in either encoding (HttpStages sends binary by default, shared.wire)."""
    from shared import wire

    return wire.parse(content, model) if wire.is_binary(content_type) else model.model_validate_json(content)


def fake_transports(fake: FakeStages, hook=None) -> dict:
    """httpx transports that serve `fake` over (mock) HTTP, for HttpStages: the real client, deadlines and
    breakers in front of the fake stages. `hook(service, request)` may answer first (an httpx.Response) or
    return None; every stage's /readyz answers ready."""
    import httpx

    from shared.contracts import ServiceInfo

    routes = stage_routes(fake)

    def transport(service: str) -> httpx.MockTransport:
        async def handle(request: httpx.Request) -> httpx.Response:
            if hook is not None and (answer := await hook(service, request)) is not None:
                return answer
            if request.url.path == "/readyz":
                return httpx.Response(200, json={"service": service, "ready": True, "backend": "fake"})
            if request.url.path == "/v1/info":   # every fake stage runs with the kitchen spec
                info = ServiceInfo(service=service, ready=True, backend="fake", inputs=[], outputs=[],
                                   spec=load_spec("kitchen").info())
                return httpx.Response(200, content=info.model_dump_json(), headers={"content-type": "application/json"})
            model, method = routes[request.url.path]
            try:
                result = await method(read_body(model, request.content, request.headers.get("content-type")))
            except StageError as exc:
                return httpx.Response(500, text=f"Traceback: {exc.message}")
            return httpx.Response(200, content=result.model_dump_json(), headers={"content-type": "application/json"})

        return httpx.MockTransport(handle)

    return {s: transport(s) for s in ("world_model", "segmentation", "inpainting", "depth", "verifier")}
