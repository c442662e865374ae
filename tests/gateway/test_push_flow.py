"""The whole gateway flow in process on a push-like spec (96 px, 2-d plans, `hold`, plane depth, push_to_zone):
a randomly initialised planar world-model checkpoint stands in for the trained one, so this checks that every
stage takes the spec's shapes and the verifier is reached, not what it decides."""

import asyncio
import base64
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from gateway.flow import ReoiFlow
from gateway.local import LocalStages
from services.world_model.model.checkpoint import save_checkpoint
from services.world_model.model.config import NormStats, WorldModelConfig
from services.world_model.model.world_model import WorldModel
from shared.contracts import ReimagineRequest, SelectRequest
from shared.settings import Settings
from tests.services.test_push_stages import PROTOTYPES, scene

SPEC = str(Path(__file__).resolve().parents[1] / "spec" / "push_like.yaml")


@pytest.fixture(scope="module")
def flow(tmp_path_factory) -> ReoiFlow:
    folder = tmp_path_factory.mktemp("push_wm")
    torch.manual_seed(0)
    cfg = WorldModelConfig(image_size=96, grid=12, action_dim=2, proprio_dim=2, position_dims=2, gripper_index=None,
                           max_step_m=0.1, latent_dim=8, encoder_channels=(8, 8), decoder_channels=(8, 8, 8),
                           pred_width=16, pred_depth=1, pred_heads=2, norm=NormStats.identity(2, 2))
    save_checkpoint(WorldModel(cfg), Path(folder))
    settings = Settings(spec=SPEC, world_model_checkpoint=folder, segmentation_prototypes=PROTOTYPES)
    return ReoiFlow(LocalStages(settings), settings)


def observation() -> str:
    ok, png = cv2.imencode(".png", cv2.cvtColor(scene(), cv2.COLOR_RGB2BGR))
    return base64.b64encode(png.tobytes()).decode()


PLANS = [[[-0.15, -0.15], [-0.05, -0.05], [0.05, 0.05]], [[-0.15, -0.15], [-0.15, 0.0], [-0.15, 0.1]]]


@pytest.mark.parametrize("mode", ["reoi", "direct"])
def test_select_reaches_the_verifier_with_the_push_spec(flow, mode):
    answer = asyncio.run(flow.select(SelectRequest(observation=observation(), proprio=[-0.15, -0.15], plans=PLANS,
                                                   mode=mode)))
    assert "verify" in answer.timings_ms, answer
    assert len(answer.plans) == 2 and answer.decision in ("execute", "escalate")
    assert all(p.status in ("safe", "unsafe", "fails_task") for p in answer.plans)


def test_reimagine_returns_96_px_frames_of_every_plan(flow):
    answer = asyncio.run(flow.reimagine(ReimagineRequest(observation=observation(), proprio=[-0.15, -0.15],
                                                         plans=PLANS)))
    assert answer.frames.to_numpy("frames").shape == (2, 3, 96, 96, 3)
