"""warpfrs: prediction-based stochastic forward reachable sets for highway collision risk.

The public API, loaded on first use (PEP 562), so that `import warpfrs.errors` and the packages
built on the engine cost nothing until they touch it; Warp itself is imported when a kernel
first runs.
"""
import importlib

__version__ = "0.2.0"

_API = {"Axis": "grid", "Grid": "grid", "Inputs": "grid", "Constraints": "constraints",
        "Engine": "engine", "Vehicle": "collision", "InputError": "errors", "Initial": "initial",
        "BoxModel": "models", "MarkovModel": "models", "PredictedModel": "models",
        "Result": "frs", "propagate": "frs"}

__all__ = sorted(_API)


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'warpfrs' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"warpfrs.{_API[name]}"), name)
    globals()[name] = value
    return value
