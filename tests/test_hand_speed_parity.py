"""The fast hand pipeline gives the outputs of the old one (commit da00dc0) on synth-rendered frames.

The fixture (tests/hand_fixture.py) froze, at da00dc0, observe_hand's reason, box, theta, crop,
mask and points and hand_frame_features' vector on 18 rendered frames (576x768 and 288x384,
each found from scratch and while tracking). Tolerances: reasons, boxes and point counts exact;
theta 1e-9 rad; crop and mask to the float16 they are stored in (4e-3, 1e-3); the stored sample of
points 1e-5 Hp; the features 1e-4 (HOG in percent 1e-3), phi exact.
"""

from __future__ import annotations

import hand_fixture
import numpy as np
import pytest

from wheelintent.core.hand import HandParams, HandTrack, observe_hand
from wheelintent.core.hand_features import (
    HAND_FEATURE_INDEX,
    HAND_FEATURE_NAMES,
    HandFeatureModel,
    hand_frame_features,
    scaled_hand_k,
)

pytestmark = pytest.mark.slow

HOG = [HAND_FEATURE_INDEX[n] for n in ("hog_h", "hog_v", "hog_d1", "hog_d2", "hog_none")]


@pytest.fixture(scope="module")
def frozen() -> dict[str, np.ndarray]:
    with np.load(hand_fixture.FIXTURE) as d:
        return {k: d[k] for k in d.files}


@pytest.fixture(scope="module")
def now() -> list[tuple[object, ...]]:
    """(obs, features, grey features, digest) of today's code on every fixture frame, in fixture order."""
    params = HandParams(hand_length_frac=0.5625)
    rot, vert = hand_fixture.templates()
    model = HandFeatureModel(
        k=scaled_hand_k(params.crop_size[1]), rotation_templates=rot, vertical_templates=vert
    )
    grey = HandFeatureModel(k=model.k, symmetry_image="grey")
    out: list[tuple[object, ...]] = []
    track, last = HandTrack(), -1
    for si, _fi, frame in hand_fixture.frames():
        if si != last:
            track, last = HandTrack(), si
        for tracked in (False, True):
            obs, nxt = observe_hand(frame, params, track if tracked else None)
            f = (
                hand_frame_features(obs.crop, obs.points, obs.theta, model, obs.mask)
                if obs.ok
                else None
            )
            g = (
                hand_frame_features(obs.crop, obs.points, obs.theta, grey, obs.mask)
                if obs.ok
                else None
            )
            out.append((obs, f, g, hand_fixture.frame_digest(frame)))
            if tracked:
                track = nxt
    return out


def test_synth_renders_the_frozen_frames(frozen, now) -> None:
    assert len(now) == len(frozen["reason"])
    assert [d for *_, d in now] == frozen["digest"].tolist(), (
        "synth renders other frames: regenerate the fixture"
    )
    assert {"ok", "at_edge", "lost", "no_skin"} <= set(frozen["reason"].tolist())


def _same_observation(obs, frozen, i: int) -> None:
    """obs equals the frozen observation i (module docstring's tolerances)."""
    assert obs.reason == frozen["reason"][i], i
    box = obs.box if obs.box is not None else (-1, -1, -1, -1)
    assert tuple(box) == tuple(frozen["box"][i]), i
    if obs.theta is None:
        assert np.isnan(frozen["theta"][i]), i
    else:
        assert obs.theta == pytest.approx(float(frozen["theta"][i]), abs=1e-9), i
    if not obs.ok:
        return
    np.testing.assert_allclose(
        obs.crop, frozen["crop"][i].astype(np.float32), atol=4e-3, err_msg=str(i)
    )
    np.testing.assert_allclose(
        obs.mask, frozen["mask"][i].astype(np.float32), atol=1e-3, err_msg=str(i)
    )
    assert obs.crop.dtype == obs.mask.dtype == obs.points.dtype == np.float32
    assert len(obs.points) == frozen["n_points"][i], i
    order = np.lexsort((obs.points[:, 1], obs.points[:, 0]))
    sample = obs.points[order][::7][:600]
    np.testing.assert_allclose(
        sample, frozen["points_sorted"][i][: len(sample)], atol=1e-5, err_msg=str(i)
    )


def test_observation_matches_the_old_code(frozen, now) -> None:
    for i in range(len(now)):
        _same_observation(now[i][0], frozen, i)


def test_features_match_the_old_code(frozen, now) -> None:
    phi = HAND_FEATURE_INDEX["phi"]
    rest = [j for j in range(len(HAND_FEATURE_NAMES)) if j not in HOG and j != phi]
    n_ok = 0
    for i, (obs, f, g, _d) in enumerate(now):
        if not obs.ok:
            continue
        n_ok += 1
        for got, key in ((f, "features"), (g, "features_grey")):
            want = frozen[key][i]
            assert got.dtype == np.float64 and got.shape == want.shape
            assert got[phi] == want[phi], (i, key)
            np.testing.assert_allclose(
                got[rest], want[rest], rtol=1e-4, atol=1e-4, err_msg=f"{i} {key}"
            )
            np.testing.assert_allclose(got[HOG], want[HOG], atol=1e-3, err_msg=f"{i} {key}")
    assert n_ok >= 30
