"""The alarm, one rule for every command and table: P_col reaches the threshold, `p >= threshold`.

`THRESHOLD` is the paper's 20 % level: an event's `t20` is its first assessment time with an
alarm, and `assess`, `traffic` and calibrate's summary count alarms at it; the sweep's
warning-time table and the forecast scores apply the same comparison at other thresholds.
"""
import numpy as np

THRESHOLD = 0.2
LEVEL = f"{THRESHOLD:.0%}"   # the threshold as text, "20%"
RULE = f"P_col >= {LEVEL}"   # the alarm as text


def alarms(p, threshold: float = THRESHOLD) -> np.ndarray:
    """Whether each P_col of ``p`` raises an alarm at ``threshold`` (NaN, a skipped time, does not)."""
    return np.asarray(p) >= threshold


def first_alarm(times, p, threshold: float = THRESHOLD):
    """The first time of ``times`` (s) whose P_col of ``p`` raises an alarm; None if none does."""
    hit = np.flatnonzero(alarms(p, threshold))
    return float(np.asarray(times)[hit[0]]) if len(hit) else None
