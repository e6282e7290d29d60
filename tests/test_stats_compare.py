"""`warpfrs data stats --compare`: time-weighted, rate-independent statistics of sets of recordings.

Checked on the hand-specified fixture (tests/fixtures/highd, 25 Hz) and on one small recording,
written at 25 Hz and at 10 Hz, whose values follow in closed form: three cars on a two-lane
carriageway for 10 s, A at 20 m/s changing one lane to the left along a minimum-jerk profile over
4 s, B accelerating from 10 to 16 m/s, C at 30 m/s.
"""
import os

import numpy as np
import pytest

from predictor.data.highd_format import LOWER
from predictor.data.highd_writer import CarriagewayTracks, layout_markings, write_recording
from predictor.data.stats import comparison_rows, format_comparison, summarise, weighted_percentile
from warpfrs.cli import main

FIXTURE = os.path.join(os.path.dirname(__file__), "fixtures", "highd")
W = 3.75       # m, lane width
SECONDS = 10.0  # s per track
T_CHANGE, D = 4.0, W  # s and m of A's lane change, which starts at 3 s


def three_cars(frame_rate: int):
    """(frame, key, position, velocity, acceleration) rows of the three cars, road frame."""
    t = np.arange(round(SECONDS * frame_rate)) / frame_rate
    u = np.clip((t - 3.0) / T_CHANGE, 0.0, 1.0)
    inside = (t > 3.0) & (t < 3.0 + T_CHANGE)
    y = W / 2 + D * (10 * u**3 - 15 * u**4 + 6 * u**5)
    vy = np.where(inside, D / T_CHANGE * 30 * u**2 * (1 - u) ** 2, 0.0)
    ay = np.where(inside, D / T_CHANGE**2 * 60 * u * (1 - u) * (1 - 2 * u), 0.0)
    zero, one = np.zeros_like(t), np.ones_like(t)
    cars = {
        1: (20 * t, y, 20 * one, vy, zero, ay),            # A
        2: (10 * t + 0.3 * t**2, W / 2 * one, 10 + 0.6 * t, zero, 0.6 * one, zero),  # B
        3: (30 * t, W / 2 * one, 30 * one, zero, zero, zero),  # C, in the right lane as B
    }
    rows = []
    for key, (x, yy, vx, vyy, ax, ayy) in cars.items():
        rows.append((np.arange(len(t)) + 1, np.full(len(t), key), np.stack([x, yy], 1),
                     np.stack([vx, vyy], 1), np.stack([ax, ayy], 1)))
    return [np.concatenate(c) for c in zip(*rows)]


def write_cars(folder: str, frame_rate: int) -> str:
    """The three cars as recording 01 of ``folder`` at ``frame_rate`` Hz; returns ``folder``."""
    frame, key, pos, vel, acc = three_cars(frame_rate)
    lane = np.clip(np.floor(pos[:, 1] / W), 0, 1).astype(np.int64)
    cw = CarriagewayTracks(direction=LOWER, frame=frame, vehicle=key, position=pos, velocity=vel,
                           acceleration=acc, lane=lane, sizes={k: (4.5, 1.8, False) for k in (1, 2, 3)},
                           section=(0.0, 300.0))
    write_recording(folder, 1, [cw], *layout_markings((2, 2), (W, W)), frame_rate,
                    {"locationId": 0, "speedLimit": -1, "month": "-", "weekDay": "-", "startTime": "-"})
    return folder


@pytest.fixture(scope="module", params=[25, 10], ids=["25Hz", "10Hz"])
def written(request, tmp_path_factory):
    """(frame rate, folder) of the three cars written at 25 and at 10 Hz."""
    return request.param, write_cars(str(tmp_path_factory.mktemp("cars")), request.param)


def test_weighted_percentile_is_hazen_for_equal_weights_and_counts_weight():
    v = np.array([3.0, 1.0, 4.0, 1.5, 9.0, 2.6])
    q = [5, 10, 50, 90, 95]
    np.testing.assert_allclose(weighted_percentile(v, np.ones(6), q),
                               np.percentile(v, q, method="hazen"))
    # 2 holds three quarters of the weight: its middle is at 0.625, 1's at 0.125
    np.testing.assert_allclose(weighted_percentile([2.0, 1.0], [3.0, 1.0], [10, 50, 70]),
                               [1.0, 1.75, 2.0])
    np.testing.assert_allclose(weighted_percentile(v, np.full(6, 0.04), q),
                               weighted_percentile(v, np.ones(6), q))
    assert np.isnan(weighted_percentile([], [], 50))


def test_fixture_values_by_hand():
    """Four cars at 30 m/s for 534 frames, the truck at 25 -> 22.6 m/s braking at 0.5 m/s^2 for
    121 frames (18.5 % of the time), two lane changes of 3.0 s."""
    s = summarise([FIXTURE])
    np.testing.assert_allclose(s["vehicle_hours"], 655 / 25 / 3600)
    rows = dict(comparison_rows(s))
    assert rows["speed m/s, p10 / median / p90"].endswith(" / 30.00 / 30.00")
    assert rows["ax m/s^2, p5 / p95"] == "-0.50 / 0.00"
    assert rows["lane changes per vehicle-hour"] == f"{2 / (655 / 25 / 3600):.1f}"  # 274.8
    assert rows["lane changes per vehicle"] == "0.400"
    assert rows["lane-change duration s, median (p10-p90)"] == "3.00 (3.00-3.00)"
    assert rows["visible s per vehicle, median"] == f"{121 / 25:.1f}"  # 111, 121, 121, 151, 151


def test_three_cars_in_closed_form(written):
    rate, folder = written
    s = summarise([folder])
    dt = 1 / rate
    assert (s["vehicles"], s["lane_changes"], s["left"], s["right"]) == (3, 1, 1, 0)
    np.testing.assert_allclose(s["vehicle_hours"], 3 * SECONDS / 3600)
    # over time: a third each at B's 10..16 (uniform), A's 20, C's 30
    p10, p50, p90 = weighted_percentile(s["speed"], s["frame_s"], [10, 50, 90])
    assert abs(p10 - (10 + 0.3 * 6)) <= 0.6 * dt and p50 == 20.0 and p90 == 30.0
    np.testing.assert_allclose(weighted_percentile(s["ax"], s["frame_s"], [5, 95]), [0.0, 0.6],
                               atol=1e-3)
    # minimum jerk: |vy| >= 0.1 m/s for 3.49 s of the 4 s, peak |ay| 5.77 d / T^2 = 1.352 m/s^2
    (duration,), (peak,) = s["duration"], s["peak_ay"]
    assert abs(duration - 3.489) <= dt
    assert abs(peak - 10 / np.sqrt(3) * D / T_CHANGE**2) < 0.01
    # Edie: 2.1 x the stretch driven in 10 s on 2 lanes; 3 cars on C's 300 m and 2 lanes
    rows = dict(comparison_rows(s))
    assert rows["flow per lane, veh/h"] == "378"
    assert abs(float(rows["density per lane, veh/km"]) - 5.0) <= 0.1


def test_rate_independent(tmp_path_factory):
    """The same motion at 25 and 10 Hz gives the same table, up to sampling of a lane change's
    edges (one frame of 0.1 s) and the Edie stretch's last frame."""
    tables = {rate: dict(comparison_rows(summarise([write_cars(str(tmp_path_factory.mktemp("same")),
                                                                rate)])))
              for rate in (25, 10)}
    exact = ("vehicles", "vehicle-hours in view", "flow per lane, veh/h", "truck share",
             "ax m/s^2, p5 / p95", "visible s per vehicle, median", "lane changes",
             "lane changes per vehicle-hour", "lane changes per vehicle")
    for name in exact:
        assert tables[25][name] == tables[10][name], name
    assert tables[25]["speed m/s, p10 / median / p90"].split(" / ")[1:] == ["20.00", "30.00"]
    assert tables[10]["speed m/s, p10 / median / p90"].split(" / ")[1:] == ["20.00", "30.00"]


def test_cli_compare_labels_columns_by_folders(tmp_path, capsys):
    assert main(["data", "stats", FIXTURE, "--compare", FIXTURE, FIXTURE,
                 "--compare", FIXTURE]) == 0
    out = capsys.readouterr().out
    header = out.splitlines()[0]
    fixture = os.path.normpath(FIXTURE)
    assert header == f"| quantity | {fixture} | {fixture} + {fixture} | {fixture} |"
    assert "| lane changes | 2 | 4 | 2 |" in out
    assert format_comparison([("a", summarise([FIXTURE]))]).splitlines()[1] == "|---|---|"
