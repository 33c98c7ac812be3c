"""The static residual: small instances decided by how well the static scene explains them (exact ray-cast scenes)."""

import numpy as np
import pytest
from helpers.box_scenes import render_box_scene
from helpers.monorec_scenes import Plane

from datagen.stages.moving_far import FarEvidence, far_evidence
from datagen.stages.moving_residual import depth_test, residual_decisions, small_instances, static_residuals
from datagen.stages.types import Instances

BOX_Z = 12.0  # metres: about 2 px of static motion per frame where the box is, 6 px of stereo disparity
K = 4  # frames t-4 .. t+4
RANGE = (0.0025, 0.33)
SWEEP = dict(inverse_depth_range=RANGE, steps=64, min_pixels=10, max_pixels=128, min_width=4.0)


def box_scene(towards: float = 0.0, across: float = 0.0):
    """A textured box face 3 m right of the camera's path at BOX_Z before a far textured wall, moving
    ``towards`` the camera and ``across`` its path (m/frame); the camera drives forward 1 m/frame."""

    def planes(frame: int):
        x0 = 2.0 + across * frame
        box = Plane(BOX_Z - towards * frame, seed=2, x_range=(x0, x0 + 2.0), y_range=(-1.0, 1.0))
        return [Plane(200.0, seed=1), box]

    return render_box_scene(planes, BOX_Z, K)


def residual(scene):
    views, far, instances = scene
    stereo = far_evidence(
        views, far, instances, min_flow=0.0, min_margin=0.1, threshold=1.25, **SWEEP
    ).stereo  # min_flow 0: swept, not selected
    assert stereo[0] == pytest.approx(1 / BOX_Z, rel=0.1)
    return static_residuals(views, far, instances, stereo, np.array([True]), **SWEEP)[0]


@pytest.mark.parametrize(
    "motion, low, high",
    [(dict(), 0.9, 1.05), (dict(towards=1.0), 1.3, 100), (dict(towards=-0.5), 1.3, 100), (dict(across=-0.3), 1.1, 100)],
)
def test_static_residual_of_static_oncoming_and_crossing_boxes(motion, low, high):
    # The static box fits its stereo depth best. A box closing in (or driving ahead) fits another depth much
    # better; one crossing at 3 m/s fits none well, q_s only a little worse (the residual is weak on crossing
    # motion: 1.05 at 0.5 m/s here; the small-instance rule also takes the depth test).
    assert low <= residual(box_scene(**motion)) <= high


def test_no_stereo_depth_or_not_asked_gives_no_residual():
    views, far, instances = box_scene()
    nan = np.full(1, np.nan)
    assert np.isnan(static_residuals(views, far, instances, nan, np.array([True]), **SWEEP)).all()
    asked_not = static_residuals(views, far, instances, np.full(1, 1 / BOX_Z), np.array([False]), **SWEEP)
    assert np.isnan(asked_not).all()
    tiny = dict(SWEEP, min_pixels=10**6)
    assert np.isnan(static_residuals(views, far, instances, np.full(1, 1 / BOX_Z), np.array([True]), **tiny)).all()


def test_depth_test_is_the_pooled_median():
    value = np.array([[0.01, 0.02, 0.03], [0.5, 0.5, 0.5]])
    valid = np.array([[True, True, True], [False, False, False]])
    mask = np.ones((2, 3), bool)
    assert depth_test(value, valid, mask, 0.014, 3) is True
    assert depth_test(value, valid, mask, 0.025, 3) is False
    assert depth_test(value, valid, mask, 0.014, 4) is None  # too few valid pixels


def _instances(n_pixels):
    masks = np.zeros((3, 4, 10), bool)
    for i, n in enumerate(n_pixels):
        masks[i].flat[:n] = True
    return Instances(masks, ("car",) * 3, np.ones(3, np.float32), np.arange(3))


def test_small_instances_are_those_far_evidence_leaves():
    inst = _instances([5, 30, 8])
    nan = np.full(3, np.nan)
    far = FarEvidence(nan, nan, nan, nan, np.array([False, False, True]), np.zeros(3, bool), np.zeros(3, bool))
    assert small_instances(inst, far, 10).tolist() == [True, False, False]


def test_both_tests_must_hold_and_either_missing_leaves_it_undecided():
    masks = np.zeros((3, 2, 6), bool)
    masks[0, :, 0:2], masks[1, :, 2:4], masks[2, :, 4:6] = True, True, True
    inst = Instances(masks, ("car",) * 3, np.ones(3, np.float32), np.arange(3))
    value = np.full((2, 6), 0.05)
    value[:, 2:4] = 0.001  # instance 1: the depth test fails
    valid = np.ones((2, 6), bool)
    residuals = np.array([1.5, 1.5, np.nan])  # instance 2: no residual
    start = np.ones((2, 6), bool)
    m, e = residual_decisions(
        start,
        start,
        inst,
        np.array([True, True, True]),
        residuals,
        value,
        valid,
        depth_threshold=0.014,
        residual_threshold=1.1,
        min_pixels=2,
    )
    assert m[masks[0]].all() and e[masks[0]].all()
    assert not m[masks[1]].any() and e[masks[1]].all()  # static
    assert not m[masks[2]].any() and not e[masks[2]].any()  # undecided
    residuals[0] = 1.05  # the depth test alone is not enough
    m, _ = residual_decisions(
        start,
        start,
        inst,
        np.array([True, False, False]),
        residuals,
        value,
        valid,
        depth_threshold=0.014,
        residual_threshold=1.1,
        min_pixels=2,
    )
    assert not m[masks[0]].any() and m[masks[1]].all()  # instance 1 not asked: kept
