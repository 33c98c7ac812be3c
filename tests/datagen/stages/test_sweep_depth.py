"""From sweep scores to depth: the eq. 4 combination against the network's, aggregation, the best step."""

import numpy as np
import pytest
import torch

from datagen.stages.plane_sweep import SweepScores
from datagen.stages.sweep_depth import Volume, aggregated_volume, best_step
from monorec.cost_volume import compute_cost_volume, cost_volume_depths

NEAR, FAR = 0.33, 0.0025


def _volume(cost: np.ndarray, valid=None, scale=None) -> Volume:
    cost = np.asarray(cost, np.float32)
    return Volume(cost, scale, np.ones(cost.shape[1:], bool) if valid is None else valid)


def test_best_step_recovers_a_parabola_vertex_between_steps():
    steps, true_index = 32, 10.3
    k = np.arange(steps, dtype=np.float32).reshape(steps, 1, 1)
    cost = np.broadcast_to(1 - 0.01 * (k - true_index) ** 2, (steps, 2, 3))  # a parabola in inverse depth
    depth, ok = best_step(_volume(cost), (NEAR, FAR), subpixel=True, min_margin=0.0)
    assert ok.all() and depth.dtype == np.float32
    np.testing.assert_allclose(depth, 1 / (FAR + true_index * (NEAR - FAR) / (steps - 1)), rtol=1e-4)
    coarse, _ = best_step(_volume(cost), (NEAR, FAR), subpixel=False, min_margin=0.0)
    np.testing.assert_allclose(coarse, 1 / (FAR + 10 * (NEAR - FAR) / (steps - 1)), rtol=1e-5)


def test_first_maximum_wins_and_end_steps_are_not_refined():
    cost = np.zeros((8, 1, 2), np.float32)
    cost[[2, 5], 0, 0] = 1.0  # a tie: the first (farther) step, as torch.argmax
    cost[:, 0, 1] = np.linspace(1, 0, 8)  # best at step 0 (farthest): not refined
    depth, ok = best_step(_volume(cost), (NEAR, FAR), subpixel=True, min_margin=0.0)
    assert ok.all()
    assert depth[0, 0] == pytest.approx(1 / (FAR + 2 * (NEAR - FAR) / 7), rel=1e-5)
    assert depth[0, 1] == pytest.approx(400.0)


def test_flat_volume_and_unseen_pixels_are_invalid_and_the_margin_scales():
    cost = np.zeros((8, 2, 2), np.float32)
    cost[3, 0, 0] = 0.5  # a real maximum at one pixel: margin 0.5 - 0.5 / 8
    valid = np.ones((2, 2), bool)
    valid[1, 1] = False
    _, ok = best_step(_volume(cost, valid), (NEAR, FAR), subpixel=True, min_margin=0.0)
    assert ok.tolist() == [[True, False], [False, False]]
    _, ok = best_step(_volume(cost), (NEAR, FAR), subpixel=True, min_margin=0.43)
    assert ok[0, 0]
    # Scores times 4 with scale 4 are the same volume: the margin is tested before the scale.
    scaled = _volume(4 * cost, scale=np.full((2, 2), 4, np.float32))
    assert best_step(scaled, (NEAR, FAR), subpixel=True, min_margin=0.43)[1][0, 0]
    assert not best_step(scaled, (NEAR, FAR), subpixel=True, min_margin=0.44)[1][0, 0]


def _network_volume(seed: int, n_frames: int):
    """Errors and validity of the network's cost volume on random images, and its weighted volume C."""
    g = torch.Generator().manual_seed(seed)
    h, w = 24, 40
    image = lambda: torch.rand(1, 3, h, w, generator=g) - 0.5
    k = torch.eye(4)[None]
    k[0, 0, 0] = k[0, 1, 1] = 30.0
    k[0, 0, 2], k[0, 1, 2] = w / 2, h / 2
    poses = []
    for i in range(n_frames):
        p = torch.eye(4)[None]
        p[0, 0, 3], p[0, 2, 3] = 0.1 * (i + 1), (-1) ** i * 0.5
        poses.append(p)
    cv = compute_cost_volume(
        image(),
        torch.eye(4)[None],
        k,
        [image() for _ in poses],
        poses,
        [k] * n_frames,
        cost_volume_depths((NEAR, FAR), 12),
    )
    sweep = SweepScores((1 - 2 * cv.errors[0]).numpy(), cv.valid[0, :, 0].numpy())
    return sweep, cv.cost_volume[0].numpy(), (cv.weights[0].sum(0)[0] > 0).numpy()


@pytest.mark.parametrize("n_frames", [1, 2])
def test_weighted_combination_is_the_networks_volume(n_frames):
    sweep, expected, expected_valid = _network_volume(n_frames, n_frames)
    volume = aggregated_volume(sweep, "weighted", alpha=10.0)
    assert volume.scale is None and np.array_equal(volume.valid, expected_valid)
    assert expected_valid.mean() > 0.3
    np.testing.assert_allclose(volume.scores, expected, atol=2e-5)


def test_min_combination_takes_the_best_frame_that_sees_the_pixel():
    sweep, _, _ = _network_volume(3, 2)
    volume = aggregated_volume(sweep, "min", alpha=10.0)
    s, v = sweep.scores, sweep.valid
    expected = np.where(v[:, None], s, -np.inf).max(axis=0)
    assert np.array_equal(volume.valid, v.any(axis=0))
    np.testing.assert_allclose(volume.scores[:, volume.valid], expected[:, volume.valid], atol=1e-6)
    assert (volume.scores[:, ~volume.valid] == 0).all()


def test_aggregation_keeps_a_constant_volume_and_ignores_invalid_pixels():
    const = np.full((1, 4, 9, 9), 0.3, np.float32)
    spoiled = const.copy()
    spoiled[0, :, 4, 4] = 9.0
    valid = np.ones((1, 9, 9), bool)
    valid[0, 4, 4] = False
    box = aggregated_volume(SweepScores(spoiled, valid), "min", alpha=10.0, aggregation="box", window=5)
    mean = box.scores / box.scale  # the box sums over the valid pixels of each box
    np.testing.assert_allclose(mean[:, box.valid], 0.3, rtol=1e-6)
    guide = np.random.default_rng(0).random((9, 9)).astype(np.float32)
    guided = aggregated_volume(SweepScores(const, valid | True), "min", 10.0, "guided", 5, guide, 1e-3)
    np.testing.assert_allclose(guided.scores, 0.3, atol=1e-5)
    with pytest.raises(ValueError, match="aggregation"):
        aggregated_volume(SweepScores(const, valid), "min", 10.0, "median", 5)
    with pytest.raises(ValueError, match="combination"):
        aggregated_volume(SweepScores(const, valid), "mean", 10.0)
