"""Input models: where the probabilities of the accelerations come from.

An input model has `run(engine, p0, steps, kernel, absorb) -> (p, outside, stuck, q, hit)`:
`predicted.PredictedModel` (the paper's mixture of bivariate normals, a `BoxModel`) and
`markov.MarkovModel` (Althoff's baseline, a joint chain over state and input).
"""
from warpfrs.models.markov import MarkovModel
from warpfrs.models.predicted import BoxIntegrals, BoxModel, PredictedModel

__all__ = ["BoxIntegrals", "BoxModel", "MarkovModel", "PredictedModel"]
