"""The real-time paths: many vehicles per call, buffers and (on CUDA) a graph kept between calls.

- `RealtimeFRS` (`predicted.py`): the predicted model's FRS + collision;
- `RealtimeMarkov` (`markov.py`): the Markov baseline's;
- `LaunchForm` (`form.py`): how `RealtimeFRS` launches its steps;
- both on `base.Realtime` (staging, read-back, capacity, graphs, region plans, the one-caller
  guard).
"""
from warpfrs.realtime.form import LaunchForm, kernels
from warpfrs.realtime.markov import RealtimeMarkov
from warpfrs.realtime.predicted import RealtimeFRS

__all__ = ["LaunchForm", "RealtimeFRS", "RealtimeMarkov", "kernels"]
