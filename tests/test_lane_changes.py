"""LC-LSTM's detection lead before a lane change: the rule on hand-made probabilities, and the two lane
changes of the hand-specified highD fixture with stand-in models whose answers can be worked out."""
import os

import numpy as np
import pytest
import torch

from predictor.constants import KEEP, LEFT, RIGHT
from predictor.data.samples import extract, load_scenes
from predictor.lane_changes import detect, detection_lead, lane_changes, split_vehicles, summarise

FIXTURE = os.path.join(os.path.dirname(__file__), "fixtures", "highd")
RATE = 25.0  # Hz, the fixture's frame rate


@pytest.mark.parametrize("p, lead", [
    ([0.1, 0.6, 0.7, 0.9, 0.8, 0.0], 4),  # from frame 1 on; the crossing frame's own answer does not matter
    ([0.9, 0.2, 0.6, 0.7, 0.5, 0.0], 3),  # a miss at frame 1: the run that reaches the crossing starts at 2
    ([0.9, 0.9, 0.9, 0.9, 0.4, 0.8], 0),  # the last frame before the crossing misses: only at the crossing
    ([0.9, 0.9, 0.9, 0.9, 0.4, 0.3], None),  # not detected
    ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], None),
])
def test_detection_lead_by_hand(p, lead):
    assert detection_lead(np.arange(6), p, 5) == lead  # assessment frames 0..5, the crossing at frame 5


def test_detection_lead_without_the_crossing_frame_and_in_seconds():
    assert detection_lead([1.0, 1.2, 1.4], [0.4, 0.5, 0.6], 1.6) == pytest.approx(0.4)  # P >= 0.5 counts
    assert detection_lead([1.0, 1.2, 1.4], [0.6, 0.6, 0.4], 1.6) is None


def near_marking(batch):
    """P = 1 for the side the vehicle moves to once its centre is more than half way to a marking, else keep."""
    p = torch.zeros(len(batch), 3, dtype=torch.float64)
    near = batch.lane_dev.abs() > 0.5
    side = torch.where(batch.vel[:, -1, 1] > 0, LEFT, RIGHT)
    p[~near, KEEP] = 1.0
    p[near, side[near]] = 1.0
    return p


def test_fixture_lane_changes_and_their_leads():
    scenes = load_scenes([FIXTURE])
    # car 1: left, its centre in the new lane from frame 79; car 3: right, from frame 59; both assessed from
    # frame 51, the first with a 2-s history (the tracks start at frame 1); one scene per carriageway
    found = {scene.tracks[k].id: (scene.tracks[k].frame[c], scene.tracks[k].frame[s], d)
             for scene in scenes for k, c, s, d in lane_changes(scene)}
    assert found == {1: (79, 51, LEFT), 3: (59, 51, RIGHT)}
    changes = {c.vehicle: c for c in detect(scenes, near_marking)}
    # car 1 moves 0.05 m per frame from frame 41, from its lane's centre (1.875 m from the marking): it is
    # more than half way (0.9375 m) from frame 60 on, 19 frames before the crossing
    assert changes[1].direction == LEFT and changes[1].crossing == pytest.approx(79 / RATE)
    assert changes[1].window == pytest.approx(28 / RATE) and changes[1].lead == pytest.approx(19 / RATE)
    # car 3 (from frame 21) is half way from frame 40: detected at its first assessment time, the whole window
    assert changes[3].direction == RIGHT and changes[3].lead == changes[3].window == pytest.approx(8 / RATE)
    s = summarise(list(changes.values()))
    assert (s["lane_changes"], s["left"], s["right"], s["detected_before"], s["not_detected"]) == (2, 1, 1, 2, 0)
    assert s["share_before"] == 1.0 and s["median_lead"] == pytest.approx((19 + 8) / 2 / RATE)


def test_a_model_that_always_says_keep_detects_nothing_and_vehicles_select():
    scenes = load_scenes([FIXTURE])
    keep = lambda batch: torch.tensor([[1.0, 0.0, 0.0]]).expand(len(batch), 3)
    changes = detect(scenes, keep, vehicles={(1, 3)})
    assert [(c.vehicle, c.lead) for c in changes] == [(3, None)]
    s = summarise(changes)
    assert (s["detected_before"], s["not_detected"], s["median_lead"]) == (0, 1, None)
    assert detect(scenes, keep, vehicles=set()) == []


def test_split_vehicles_are_those_that_extract_puts_in_the_split():
    scenes = load_scenes([FIXTURE])
    arrays = extract([FIXTURE], split="train", seed=3, progress=False)
    assert split_vehicles(scenes, "train", 3) == set(zip(arrays["recording"].tolist(), arrays["vehicle_id"].tolist()))
