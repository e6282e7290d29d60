"""Sample extraction and the feature builder on the hand-specified fixture (tests/fixtures/highd).

Expected values are worked out by hand from tests/fixtures/highd/README.md: samples need frames
t - 50 .. t + 50 of the vehicle, and a sample is "left"/"right" when the lane changes within
(t, t + 50] frames.
"""
import os

import numpy as np
import pytest

from predictor.constants import KEEP, LEFT, RIGHT
from predictor.data.features import build_features
from predictor.data.samples import extract, lane_change_labels
from warpfrs.cli import main
from warpfrs.errors import InputError

FIXTURE = os.path.join(os.path.dirname(__file__), "fixtures", "highd")


@pytest.fixture(scope="module")
def samples():
    return extract([FIXTURE], progress=False)


def pick(s, vehicle, frame):
    (j,) = np.flatnonzero((s["vehicle_id"] == vehicle) & (s["frame"] == frame))
    return j


def test_shapes_and_counts(samples):
    s = samples
    n = len(s["label"])
    # car 1: frames 51..101 (51), car 3 and the truck: 51..71 (21 each), car 4: 51..101, car 5: 91..101
    assert n == 51 + 21 + 21 + 51 + 11
    # car 1 changes left at frame 79: t = 51..78 left; car 3 changes right at 59: t = 51..58 right
    assert np.bincount(s["label"]).tolist() == [155 - 28 - 8, 28, 8]
    assert set(s["frame"][(s["vehicle_id"] == 1) & (s["label"] == LEFT)]) == set(range(51, 79))
    assert set(s["frame"][(s["vehicle_id"] == 3) & (s["label"] == RIGHT)]) == set(range(51, 59))
    shapes = {"hist": (11, 2), "hist_vel": (11, 2), "hist_acc": (11, 2), "fut": (5, 2),
              "fut_vel": (5, 2), "fut_acc": (5, 2), "nbrs": (13, 3, 11, 2), "nbrs_mask": (13, 3),
              "nbrs_valid": (13, 3, 11), "can_left": (), "can_right": (), "lane_dev": ()}
    for name, shape in shapes.items():
        assert s[name].shape == (n,) + shape, name
    assert np.all(s["recording"] == 1)


def test_left_change_sample(samples):
    s = samples
    j = pick(s, 1, 61)
    assert s["label"][j] == LEFT
    # history: 6 m per 0.2 s; lateral 1.875 until frame 41, then +0.25 per 0.2 s, 2.875 at t
    np.testing.assert_allclose(s["hist"][j, 0], [-60.0, -1.0], atol=1e-5)
    np.testing.assert_allclose(s["hist"][j, 8], [-12.0, -0.5], atol=1e-5)
    np.testing.assert_allclose(s["hist"][j, -1], [0.0, 0.0])
    np.testing.assert_allclose(s["fut"][j], [[12, 0.5], [24, 1.0], [36, 1.5], [48, 2.0], [60, 2.5]],
                               atol=1e-4)
    np.testing.assert_allclose(s["hist_vel"][j, -1], [30.0, 1.25])
    np.testing.assert_allclose(s["lane_dev"][j], (2.875 - 1.875) / 1.875, atol=1e-6)
    assert s["can_left"][j] and not s["can_right"][j]
    assert (s["length"][j], s["width"][j]) == (4.5, 2.0)


def test_neighbour_grid(samples):
    s = samples
    j = pick(s, 1, 61)
    # car 4: 15 m ahead in the left lane -> row round(15 / 4.572) + 6 = 9, column 0
    # car 5: 10 m behind in the same lane -> row round(-10 / 4.572) + 6 = 4, column 1
    assert sorted(zip(*np.nonzero(s["nbrs_mask"][j]))) == [(4, 1), (9, 0)]
    np.testing.assert_allclose(s["nbrs"][j, 9, 0, -1], [15.0, 5.625 - 2.875], atol=1e-4)
    np.testing.assert_allclose(s["nbrs"][j, 9, 0, 0], [15.0 - 60.0, 5.625 - 2.875], atol=1e-4)
    # car 5 entered at frame 41: history points at frames 11..36 missing, 41..61 present
    assert s["nbrs_valid"][j, 4, 1].tolist() == [False] * 6 + [True] * 5
    np.testing.assert_allclose(s["nbrs"][j, 4, 1, 6], [-34.0, -1.0], atol=1e-4)
    np.testing.assert_array_equal(s["nbrs"][j, 4, 1, :6], 0.0)
    # the other carriageway (cars 2 and 3) never appears
    assert s["nbrs_mask"][s["vehicle_id"] == 3].sum() == 0


def test_right_change_and_truck(samples):
    s = samples
    j = pick(s, 3, 51)
    assert s["label"][j] == RIGHT
    np.testing.assert_allclose(s["lane_dev"][j], (4.125 - 5.625) / 1.875, atol=1e-6)
    assert s["can_left"][j] and s["can_right"][j]
    np.testing.assert_allclose(s["hist_vel"][j, -1], [30.0, -1.25])
    j = pick(s, 2, 51)  # truck at t = 2 s: v = 24 m/s, a = -0.5 m/s^2
    assert s["label"][j] == KEEP and s["lane_dev"][j] == 0.0
    assert s["can_left"][j] and not s["can_right"][j]
    # displacement v t + a t^2 / 2 at t = 0.4 .. 2.0 s
    t = np.arange(1, 6) * 0.4
    np.testing.assert_allclose(s["fut"][j, :, 0], 24 * t - 0.25 * t**2, atol=1e-3)
    np.testing.assert_allclose(s["fut_vel"][j, :, 0], 24 - 0.5 * t, atol=1e-4)
    np.testing.assert_allclose(s["hist_acc"][j, :, 0], -0.5)


def test_labels_take_the_first_change_within_the_horizon():
    lane = np.array([0, 0, 0, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(lane_change_labels(lane, 2),
                                  [KEEP, LEFT, LEFT, RIGHT, RIGHT, KEEP, KEEP, KEEP])


def vehicles_in(split, seed):
    try:
        return set(extract([FIXTURE], split=split, seed=seed, progress=False)["vehicle_id"].tolist())
    except InputError:  # 80/10/10 of 5 vehicles leaves a split empty
        return set()


def test_splits_are_disjoint_by_vehicle_and_balance_draws_equal_counts():
    keys = {split: vehicles_in(split, 3) for split in ("train", "val", "test")}
    assert len(keys["train"]) == 4 and len(keys["val"]) == 1 and not keys["test"]
    assert keys["train"] | keys["val"] == {1, 2, 3, 4, 5}
    assert not keys["train"] & keys["val"]
    assert vehicles_in("train", 3) == keys["train"]  # deterministic given the seed
    b = extract([FIXTURE], balance=True, seed=1, progress=False)
    assert np.bincount(b["label"]).tolist() == [8, 8, 8]
    again = extract([FIXTURE], balance=True, seed=1, progress=False)
    np.testing.assert_array_equal(b["frame"], again["frame"])
    np.testing.assert_array_equal(b["vehicle_id"], again["vehicle_id"])


def test_builder_on_plain_arrays():
    """The online loop's use: arrays in, no files; neighbours placed by position and lane."""
    t = np.arange(11) * 0.2 - 2.0
    hist = np.stack([30 * t + 100, np.full(11, 5.625)], axis=1)     # middle lane of 3
    vel = np.tile([30.0, 0.0], (11, 1))
    nbr = np.stack([hist + [-4.0, 3.75], hist + [40.0, 0.0], hist + [0.5, 0.0]])  # left, far, own cell
    nbr[0, :3] = np.nan
    f = build_features(hist, vel, np.zeros((11, 2)), nbr, [0.0, 3.75, 7.5, 11.25])
    assert f["lane_dev"] == 0.0 and f["can_left"] and f["can_right"]
    assert sorted(zip(*np.nonzero(f["nbrs_mask"]))) == [(5, 0)]   # round(-4 / 4.572) = -1
    assert f["nbrs_valid"][5, 0].tolist() == [False] * 3 + [True] * 8
    np.testing.assert_allclose(f["nbrs"][5, 0, -1], [-4.0, 3.75])


def test_cli_extract(tmp_path, capsys):
    out = tmp_path / "samples.npz"
    assert main(["data", "extract", FIXTURE, "-o", str(out), "--balance", "--seed", "1"]) == 0
    assert "wrote 24 samples" in capsys.readouterr().out
    with np.load(out) as z:
        assert np.bincount(z["label"]).tolist() == [8, 8, 8]


def one_at_a_time(hist_pos, nbr_hist, bounds):
    """The neighbour grid of one vehicle-time by the rule of `predictor.data.features`, neighbour by
    neighbour: each in its cell by its position and lane at t, the one nearest the cell's centre
    staying (the first of equals). The reference of `build_many`."""
    here = hist_pos[-1]
    lane = int(np.clip(np.searchsorted(bounds, here[1], side="right") - 1, 0, len(bounds) - 2))
    nbrs, mask, valid = np.zeros((13, 3, 11, 2)), np.zeros((13, 3), bool), np.zeros((13, 3, 11), bool)
    best = {}
    for other in nbr_hist:
        if not np.isfinite(other[-1]).all():
            continue
        rel = other - here
        row = int(np.rint(rel[-1, 0] / 4.572)) + 6
        other_lane = int(np.clip(np.searchsorted(bounds, other[-1, 1], side="right") - 1, 0, len(bounds) - 2))
        col = 1 - (other_lane - lane)
        if 0 <= row < 13 and 0 <= col < 3 and (row, col) != (6, 1):
            off = abs(rel[-1, 0] - (row - 6) * 4.572)
            if (row, col) not in best or off < best[(row, col)][0]:
                best[(row, col)] = (off, rel)
    for (row, col), (_, rel) in best.items():
        ok = np.isfinite(rel).all(axis=1)
        mask[row, col], valid[row, col] = True, ok
        nbrs[row, col][ok] = rel[ok]
    return nbrs, mask, valid


def test_many_vehicle_times_at_once_equal_one_at_a_time(rng):
    """`build_many` over random vehicle-times with random neighbours (missing histories, several in
    one cell, some beyond the grid) against the neighbour-by-neighbour reference."""
    from predictor.data.features import build_many

    bounds = np.array([0.0, 3.6, 7.4, 11.0, 14.8])
    n = 40
    t = np.arange(11) * 0.2 - 2.0
    speed = rng.uniform(20, 35, n)
    hist = np.stack([speed[:, None] * t + rng.uniform(0, 500, (n, 1)),
                     np.repeat(rng.uniform(0.2, 14.6, (n, 1)), 11, axis=1)], axis=-1)           # (N, 11, 2)
    owner = np.sort(rng.integers(0, n, 400))
    nbr = hist[owner] + np.stack([rng.uniform(-35, 35, (400, 1)), rng.uniform(-8, 8, (400, 1))], axis=-1)
    nbr += rng.normal(0, 0.3, nbr.shape)
    nbr[rng.random((400, 11)) < 0.1] = np.nan                                                 # unobserved points
    many = build_many(hist, hist * 0 + 1.0, hist * 0, nbr, owner, bounds)
    assert many["nbrs_mask"].sum() > 100 and (many["nbrs_mask"].sum(axis=(1, 2)) > 1).any()
    for b in range(n):
        nbrs, mask, valid = one_at_a_time(hist[b], nbr[owner == b], bounds)
        np.testing.assert_array_equal(many["nbrs_mask"][b], mask)
        np.testing.assert_array_equal(many["nbrs_valid"][b], valid)
        np.testing.assert_allclose(many["nbrs"][b], nbrs, atol=1e-5)
    np.testing.assert_allclose(many["hist"], hist - hist[:, -1:], atol=1e-4)
