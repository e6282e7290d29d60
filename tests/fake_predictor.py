"""A test double of `predictor.api.Predictor`: a fixed keep/left mixture, and a record of its inputs."""
import numpy as np

from predictor.api import Prediction
from scenarios import risk_loop

K = risk_loop.STEPS


class RecordingPredictor:
    """Returns a fixed keep/left mixture and keeps the arrays it was given."""

    def __init__(self, left_ay=0.5):
        self.left_ay, self.seen = left_ay, []

    def predict(self, samples):
        self.seen.append(samples)
        b = len(samples["hist"])
        probs = np.tile([0.5, 0.5, 0.0], (b, 1))
        mean = np.zeros((b, K, 3, 2))
        mean[:, :, 1, 1] = self.left_ay
        return Prediction(probs, np.repeat(probs[:, None], K, axis=1), mean, np.full((b, K, 3, 2), 0.3),
                          np.zeros((b, K, 3)))
