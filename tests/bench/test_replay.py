"""`reoi replay`: captured verifier requests come back array for array, and a replay with the capture's own spec
gives the live verifier's answers and the bench's figures exactly (sim.bench.capture, sim.bench.replay)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from shared.contracts import Instance, StaticLayer, VerifyRequest
from shared.tensors import encode_array
from sim.bench.capture import request_from_parts, request_parts
from sim.bench.replay import parse_overrides
from tests.push.test_push_bench import spec_env  # noqa: F401 - the fixture

ROOT = Path(__file__).resolve().parents[2]
PUSH_WM = ROOT / "checkpoints/push/world_model/config.json"


def test_a_request_survives_its_parts():
    rng = np.random.default_rng(0)
    k, t, h, w = 2, 3, 5, 6
    box = [0, 0, 2, 2]
    request = VerifyRequest(
        instruction="push it", frames=encode_array(rng.integers(0, 255, (k, t, h, w, 3), dtype=np.uint8)),
        id_maps=encode_array(rng.integers(0, 4, (k, t, h, w)).astype(np.int32)),
        depth=encode_array(rng.random((k, t, h, w), dtype=np.float32)),
        instances=[[[Instance(id=1, label="robot", name="pusher", score=0.5, bbox=box, area=3)] for _ in range(t)]
                   for _ in range(k)],
        static_layers=[StaticLayer(id=9, label="object", mask=encode_array((rng.random((h, w)) > 0.5).astype(np.uint8)),
                                   depth=encode_array(rng.random((h, w), dtype=np.float32)))])
    meta, arrays = request_parts(request, "reoi")
    meta = json.loads(json.dumps(meta))                      # as the capture writes it
    back = request_from_parts(meta, arrays, "reoi")
    assert back.model_dump() == request.model_dump()
    assert set(arrays) == {"reoi.frames", "reoi.id_maps", "reoi.depth", "reoi.static.0.mask", "reoi.static.0.depth"}
    layers_only = request.model_copy(update={"frames": None})    # what a gateway sends a layers-only verifier
    meta, arrays = request_parts(layers_only, "reoi")
    assert "reoi.frames" not in arrays and request_from_parts(meta, arrays, "reoi").model_dump() == layers_only.model_dump()


def test_overrides_are_geometry_fields_read_as_yaml():
    assert parse_overrides(["block_hold=false", "w_clearance=0.5", "touch_px=2"]) == {
        "block_hold": False, "w_clearance": 0.5, "touch_px": 2}
    with pytest.raises(ValueError, match="before the world model"):
        parse_overrides(["threshold=0.3"])                  # a DistractorConfig field: needs a new capture
    with pytest.raises(ValueError, match="no GeometryConfig field"):
        parse_overrides(["w_clearence=0.5"])
    with pytest.raises(ValueError, match="NAME=VALUE"):
        parse_overrides(["w_clearance"])


@pytest.mark.slow
@pytest.mark.skipif(not PUSH_WM.exists(), reason="no push world-model checkpoint shipped")
def test_replay_reproduces_the_live_verifier_and_the_bench(spec_env, tmp_path):  # noqa: F811
    from reoi.cli import app
    from sim.bench.replay import replay

    runner = CliRunner()
    common = ["--spec", "push", "--trials", "2", "--plans", "4", "--seed", "11", "--no-progress"]
    captured = tmp_path / "capture"
    result = runner.invoke(app, ["replay", "capture", "--out", str(captured), *common])
    assert result.exit_code == 0, result.output
    bench = tmp_path / "bench.json"
    result = runner.invoke(app, ["bench", "--in-process", "--json", str(bench), "--report", str(tmp_path), *common])
    assert result.exit_code == 0, result.output
    live = json.loads((captured / "capture.json").read_text())["live"]
    summary = json.loads(bench.read_text())
    assert live["planning"] == summary["planning"]
    for row, path in zip(summary["rows"], sorted(captured.glob("trial_*.json"))):
        methods = json.loads(path.read_text())["methods"]
        assert {m: methods[m]["choice"]["statuses"] for m in methods} == {m: x["statuses"] for m, x in row["methods"].items()}

    same = replay([captured])
    assert same["same_verdicts"] == [6, 6] and not same["changes"]      # direct, reoi, oracle asked in both trials
    assert same["total"]["planning"] == live["planning"]
    assert same["total"]["verifier_by_method"] == live["verifier_by_method"]
    blind = replay([captured], overrides={"min_target_px": 96 * 96 + 1})   # no block is ever seen: nothing is safe
    assert blind["same_verdicts"][0] < 6
    assert all(p["escalation_rate"] == 1.0 for p in blind["total"]["planning"].values())
