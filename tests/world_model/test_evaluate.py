import json

import numpy as np
import torch
from typer.testing import CliRunner

from services.world_model.evaluate import eval_world_model, held_out_seeds, region_mae, target_tracking
from services.world_model.model.checkpoint import save_checkpoint
from services.world_model.model.world_model import WorldModel


def test_region_mae():
    a = np.zeros((1, 2, 4, 4, 3), np.uint8)
    b = np.full_like(a, 10)
    mask = np.zeros((1, 2, 4, 4), bool)
    mask[0, 0, :2] = True
    out = region_mae(a, b, mask)
    assert out[0] == 10.0 and np.isnan(out[1])


def _with_pepper(x: int, y: int) -> np.ndarray:
    frame = np.full((16, 16, 3), 200, np.uint8)
    frame[y : y + 2, x : x + 2] = (40, 168, 52)  # the pepper's palette colour: 4 green px
    return frame


def test_target_tracking_counts_kept_pepper_and_its_offset():
    empty = np.full((16, 16, 3), 200, np.uint8)
    truth = np.stack([np.stack([_with_pepper(2, 2), _with_pepper(10, 2)]), np.stack([_with_pepper(2, 2), empty])])
    pred = np.stack([np.stack([_with_pepper(2, 2), _with_pepper(10, 6)]), np.stack([empty, empty])])
    kept, error = target_tracking(pred, truth)  # step 1: kept in 1 of 2; step 2: truth shows it once, 4 px off
    assert kept == [0.5, 1.0] and error == [0.0, 4.0]


def test_held_out_seeds_exclude_training():
    seeds = held_out_seeds(4, set())
    assert len(held_out_seeds(4, {seeds[0]})) == 4 and seeds[0] not in held_out_seeds(4, {seeds[0]})


def test_eval_command_writes_json_and_strip(tiny_cfg, tmp_path):
    import typer

    torch.manual_seed(0)
    ck = save_checkpoint(WorldModel(tiny_cfg), tmp_path / "ck")
    app = typer.Typer()
    app.command()(eval_world_model)
    args = ["--checkpoint", str(ck), "--scenes", "2", "--steps", "3", "--data", str(tmp_path / "none"),
            "--json", str(tmp_path / "wm.json"), "--strip", str(tmp_path / "strip.png"), "--threads", "1"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "wm.json").read_text())
    assert report["scenes"] == 2 and report["substep_m"] == 0.12  # the service's default
    for key in ("in_distribution", "with_distractors"):
        assert len(report[key]["ssim_by_step"]) == 3 and len(report[key]["psnr_by_step"]) == 3
    assert (tmp_path / "strip.png").stat().st_size > 0
