"""Trust-region construction on synthetic functions with known Lipschitz constants, and its storage."""

from __future__ import annotations

import numpy as np
import pytest

from services.world_model.trust_region import (
    fit_embedding, fit_trust_region, lipschitz_estimate, load_trust_region, save_trust_region,
)


def _points(n=400, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, 2))


def test_estimate_of_half_norm_approaches_half_from_below_as_r_grows():
    z = _points()
    err = 0.5 * np.linalg.norm(z, axis=1)  # |f(a) - f(b)| <= 0.5 |a - b|, tight for collinear pairs
    region = fit_trust_region(z, err, threshold=1.0, r0=0.1, growth=1.25, max_radius=2.0)
    lips = [h.lipschitz for h in region.history]
    assert all(b >= a for a, b in zip(lips, lips[1:])), "L(r) must not decrease with r"
    assert all(0 < v <= 0.5 + 1e-9 for v in lips)
    assert lips[-1] > 0.49
    radii = [h.radius for h in region.history]
    assert radii[0] == pytest.approx(0.1)
    assert np.allclose(np.diff(np.log(radii)), np.log(1.25))  # r <- 1.25 r every step
    assert region.radius == pytest.approx(radii[-1]) and region.radius <= 2.0 < region.radius * 1.25
    assert region.error_bound == pytest.approx(region.lipschitz * region.radius + err.max())


def test_growth_stops_at_the_first_radius_whose_estimate_reaches_one():
    z = _points(seed=1)
    err = 0.8 * np.linalg.norm(z, axis=1) + np.where(z[:, 0] > 0.5, 0.4, 0.0)  # a step: steep for close pairs
    region = fit_trust_region(z, err, threshold=2.0, r0=0.02, growth=1.5, max_radius=3.0)
    last = region.history[-1]
    assert last.lipschitz >= 1.0 and region.radius == pytest.approx(last.radius / 1.5)
    assert region.lipschitz < 1.0


def test_threshold_keeps_only_points_under_it():
    z = _points(seed=2)
    err = np.linalg.norm(z, axis=1)
    region = fit_trust_region(z, err, threshold=0.5, max_radius=0.5)
    assert len(region.points) == int((err < 0.5).sum()) and region.errors.max() < 0.5
    with pytest.raises(ValueError, match="no training point"):
        fit_trust_region(z, err + 10, threshold=0.5)


def test_lipschitz_estimate_counts_each_close_pair_once():
    z = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 0.0]])
    lip, pairs = lipschitz_estimate(z, np.array([0.0, 0.05, 1.0]), radius=0.1)
    assert pairs == 1 and lip == pytest.approx(0.5)


def test_region_round_trips_through_safetensors_and_json(tmp_path):
    rng = np.random.default_rng(3)
    lat, plans = rng.normal(size=(60, 4, 6)).astype(np.float32), rng.uniform(0, 0.3, size=(60, 8, 4)).astype(np.float32)
    emb = fit_embedding(lat, plans, k=5)
    z = emb.embed(lat, plans)
    assert np.sqrt((z - z.mean(0)) ** 2).sum(1).mean() > 0 and z.shape == (60, 5 + 32)
    assert np.sqrt(((z - z.mean(0)) ** 2).sum(1).mean()) == pytest.approx(1.0, rel=1e-6)  # unit RMS radius
    region = fit_trust_region(z, rng.uniform(0, 1, 60), threshold=0.8, embedding=emb)
    save_trust_region(region, tmp_path)
    back = load_trust_region(tmp_path)
    assert back.radius == region.radius and back.error_bound == pytest.approx(region.error_bound)
    inside = back.check(lat[0], plans[:3])
    assert inside[0][0] and inside[0][1] == pytest.approx(0.0, abs=1e-5)
    far = back.check(lat[0] + 100, plans[:1])
    assert not far[0][0]
    assert (tmp_path / "trust_region.safetensors").stat().st_size < 1_000_000
