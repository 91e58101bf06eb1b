"""ADE/FDE on hand-made arrays; windows cut from hand-made tracks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from egonemo.predict.metrics import (
    displacement_errors,
    expected_min_over_subsets,
    rollout_errors,
    summarize,
)
from egonemo.predict.tracks import WindowConfig, busiest_scene, make_windows


def test_ade_fde_by_hand():
    future = np.array([[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]])  # (1, 3, 2)
    pred = np.stack(
        [
            future[0] + [[0.0, 1.0]],  # 1 m off at every step
            future[0] + [[0.0, 0.0], [0.0, 0.0], [3.0, 4.0]],  # exact, then 5 m off
        ]
    )[None]  # (1, 2, 3, 2)
    err = displacement_errors(pred, future, horizons=[2, 3])
    np.testing.assert_allclose(err.ade_min, [[0.0, 1.0]])  # h=2: 1 vs 0; h=3: 1 vs 5/3
    np.testing.assert_allclose(err.ade_mean, [[0.5, (1 + 5 / 3) / 2]])
    np.testing.assert_allclose(err.fde_min, [[0.0, 1.0]])
    np.testing.assert_allclose(err.fde_mean, [[0.5, 3.0]])


def test_short_future_and_ended_rollouts_are_unscored_not_zero():
    future = np.array([[[1.0, 0.0], [np.nan, np.nan]], [[1.0, 0.0], [2.0, 0.0]]])
    pred = np.zeros((2, 2, 2, 2))
    pred[:, :, :, 0] = [[1.0, 2.0]]
    pred[1, 0, 1] = np.nan  # rollout 0 of pedestrian 1 ended after one step
    pred[1, 1] += [0.0, 2.0]
    err = displacement_errors(pred, future, horizons=[1, 2])
    assert np.isnan(err.ade_min[0, 1]) and err.ade_min[0, 0] == 0.0
    assert err.fde_min[1, 1] == 2.0  # only the surviving rollout counts at h=2
    assert err.ade_mean[1, 0] == pytest.approx(1.0)  # both rollouts at h=1: 0 and 2
    summary = summarize(err)
    np.testing.assert_array_equal(summary.num_scored, [2, 1])
    np.testing.assert_array_equal(summary.num_unscored, [0, 1])
    assert summary.ade_min[1] == pytest.approx(2.0)


def test_rollout_errors_shape_and_bad_horizon():
    ade, fde = rollout_errors(np.zeros((3, 4, 5, 2)), np.zeros((3, 5, 2)), [1, 5])
    assert ade.shape == fde.shape == (3, 4, 2)
    with pytest.raises(ValueError, match="horizons"):
        rollout_errors(np.zeros((3, 4, 5, 2)), np.zeros((3, 5, 2)), [6])


def test_expected_min_over_subsets_equals_brute_force():
    rng = np.random.default_rng(0)
    values = rng.random((4, 7))
    values[3, 2] = np.nan
    got = expected_min_over_subsets(values, 3)
    for row, expected in zip(values, got, strict=True):
        finite = row[np.isfinite(row)]
        brute = np.mean([min(c) for c in itertools.combinations(finite, 3)])
        assert expected == pytest.approx(brute)


def test_windows_from_a_hand_made_track():
    # Track 7: x = t (1 m/s) sampled at 6 Hz for 3 s; track 8: a single sample (too short).
    t = np.concatenate([np.arange(19) / 6.0, [0.5]])
    ids = np.array([7] * 19 + [8])
    x = np.concatenate([t[:19], [5.0]])
    cfg = WindowConfig(
        fps=3.0, max_observed_steps=4, min_observed_steps=2, future_steps=6, stride_steps=2
    )
    win, counts = make_windows(t, ids, x, np.zeros_like(x), cfg)
    # Grid 0, 1/3, ..., 3 s: 10 points; currents 1, 3, 5, 7 (each needs one future point).
    assert counts.tracks == 2 and counts.tracks_too_short == 1 and counts.windows == 4
    np.testing.assert_allclose(win.t_now_s, [1 / 3, 1.0, 5 / 3, 7 / 3])
    first = win.observed_xy[0]
    assert np.isnan(first[:2]).all()
    np.testing.assert_allclose(first[2:, 0], [0.0, 1 / 3])
    np.testing.assert_allclose(win.future_xy[0, :, 0], [2 / 3, 1, 4 / 3, 5 / 3, 2, 7 / 3])
    np.testing.assert_array_equal(win.num_future, [6, 6, 4, 2])
    assert counts.windows_short_future == 2


def test_windows_have_the_full_history_by_default():
    # x = t sampled at 3 Hz for 3 s: 10 grid points; 4 observed steps, stride 2: the first
    # window ends at step 3 (the first with 4 positions), then 5 and 7.
    t = np.arange(10) / 3.0
    cfg = WindowConfig(fps=3.0, max_observed_steps=4, future_steps=6, stride_steps=2)
    win, _ = make_windows(t, np.zeros(10, int), t, np.zeros(10), cfg)
    np.testing.assert_allclose(win.t_now_s, [1.0, 5 / 3, 7 / 3])
    np.testing.assert_array_equal(win.num_observed, [4, 4, 4])
    np.testing.assert_allclose(win.observed_xy[0, :, 0], [0.0, 1 / 3, 2 / 3, 1.0])
    # A 3-point segment cannot give a full history: too short, counted.
    _, short = make_windows(t[:3], np.zeros(3, int), t[:3], np.zeros(3), cfg)
    assert short.windows == 0 and short.tracks_too_short == 1


def test_paper_windows_have_seven_observed_positions_each():
    t = np.arange(60) / 3.0
    win, _ = make_windows(t, np.zeros(60, int), t, np.zeros(60), WindowConfig())
    np.testing.assert_array_equal(win.num_observed, 7)
    np.testing.assert_allclose(win.t_now_s, [2.0, 6.0, 10.0, 14.0, 18.0])


def test_min_observed_steps_above_max_is_an_error():
    with pytest.raises(ValueError, match="min_observed_steps"):
        make_windows(
            [0.0], [0], [0.0], [0.0], WindowConfig(max_observed_steps=3, min_observed_steps=4)
        )


def test_windows_split_at_gaps():
    t = np.array([0.0, 0.5, 1.0, 5.0, 5.5, 6.0])
    win, counts = make_windows(
        t, np.zeros(6, int), t, np.zeros(6), WindowConfig(stride_steps=1, max_gap_s=1.0)
    )
    assert counts.segments == 2
    # No window's observed or future history spans the gap.
    spans = np.concatenate([win.observed_xy, win.future_xy], 1)[..., 0]
    assert not ((np.nanmin(spans, 1) < 2) & (np.nanmax(spans, 1) > 4)).any()


def test_busiest_scene_picks_the_time_most_windows_share():
    t = np.concatenate([np.arange(10) / 3.0, np.arange(10) / 3.0, np.arange(4) / 3.0 + 10])
    ids = np.array([0] * 10 + [1] * 10 + [2] * 4)
    win, _ = make_windows(t, ids, t, np.zeros_like(t), WindowConfig(stride_steps=3))
    picked = busiest_scene(win, max_windows=5)
    assert len(set(win.t_now_s[picked])) == 1 and len(picked) == 2
    assert set(win.track_id[picked]) == {0, 1}
