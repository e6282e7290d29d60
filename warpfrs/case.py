"""The case file of `warpfrs propagate` (docs/engine.md, "The case file"): parse, validate, run.

Every problem is reported as an `InputError` naming the key, before any kernel runs.
"""
from dataclasses import dataclass

import numpy as np

from warpfrs.collision import Vehicle, check_mode
from warpfrs.constraints import Constraints
from warpfrs.engine import MAPPINGS, check_budget, check_dt
from warpfrs.errors import InputError
from warpfrs.frs import Result, propagate
from warpfrs.grid import Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import MarkovModel, PredictedModel
from warpfrs.values import integer, number, numbers, read_json

KEYS = {"grid", "inputs", "dt", "steps", "mapping", "constraints", "initial", "model", "vehicle", "ego", "collision"}
REQUIRED = ("steps", "initial", "model", "ego")


@dataclass(frozen=True)
class Case:
    """One validated FRS problem."""

    grid: Grid
    inputs: Inputs
    dt: float
    steps: int
    mapping: str
    constraints: Constraints
    initial: Initial
    model: object
    vehicle: Vehicle
    ego: Vehicle
    ego_positions: np.ndarray
    collision: str = "product"

    @classmethod
    def load(cls, path: str) -> "Case":
        """Read (at most 16 MiB of UTF-8 JSON, `warpfrs.values.read_json`) and validate a case file."""
        return cls.from_dict(read_json(path, "case"))

    @classmethod
    def from_dict(cls, data) -> "Case":
        if not isinstance(data, dict):
            raise InputError("case: the top level must be a JSON object")
        unknown = sorted(set(data) - KEYS)
        if unknown:
            raise InputError(f"{unknown[0]}: unknown key")
        for key in REQUIRED:
            if key not in data:
                raise InputError(f"{key}: missing")
        steps = integer(data["steps"], "steps")
        mapping = data.get("mapping", "split")
        if mapping not in MAPPINGS:
            raise InputError(f"mapping: unknown mapping {mapping!r}; expected one of {', '.join(MAPPINGS)}")
        dt = number(data.get("dt", 0.4), "dt", positive=True)
        grid = Grid.moving() if data.get("grid") is None else Grid.parse(data["grid"])
        inputs = Inputs.paper() if data.get("inputs") is None else Inputs.parse(data["inputs"])
        dt = check_dt(grid, inputs, dt)
        constraints = Constraints.parse(data["constraints"]) if "constraints" in data else Constraints()
        initial = Initial.parse(data["initial"])
        model = parse_model(data["model"], steps, inputs)
        check_budget(grid, inputs, steps, joint=isinstance(model, MarkovModel))  # before p0 is allocated
        initial.distribution(grid, mapping)  # checks that the initial state lies on the grid
        vehicle = _vehicle(data.get("vehicle", {}), "vehicle", allowed={"length", "width"})
        ego_data = data["ego"]
        ego = _vehicle(ego_data, "ego", allowed={"length", "width", "positions"})
        if "positions" not in ego_data:
            raise InputError("ego.positions: missing")
        positions = numbers(ego_data["positions"], "ego.positions", (steps, 2))
        collision = check_mode(data.get("collision", "product"))
        return cls(grid, inputs, dt, steps, mapping, constraints, initial, model, vehicle, ego, positions,
                   collision)

    def run(self, device: str = "cpu", kernel: str = "scatter") -> Result:
        return propagate(self.model, self.initial, self.ego_positions, steps=self.steps, grid=self.grid,
                         inputs=self.inputs, dt=self.dt, mapping=self.mapping, constraints=self.constraints,
                         vehicle=self.vehicle, ego=self.ego, device=device, kernel=kernel, collision=self.collision)


def parse_model(value, steps: int, inputs: Inputs):
    """The input model of a case file by its `kind`."""
    if not isinstance(value, dict):
        raise InputError(f"model: expected an object, got {value!r:.60}")
    kind = value.get("kind")
    if kind == "predicted":
        model = PredictedModel.parse(value)
        if model.steps != steps:
            raise InputError(f"model.weights: has {model.steps} steps, expected steps = {steps}")
        return model
    if kind == "markov":
        model = MarkovModel.parse(value)
        model.priorities(inputs)  # checks the priority lengths against the input axes
        return model
    if kind is None:
        raise InputError("model.kind: missing")
    raise InputError(f"model.kind: unknown model kind {kind!r}; expected 'predicted' or 'markov'")


def _vehicle(value, key: str, allowed: set) -> Vehicle:
    if not isinstance(value, dict):
        raise InputError(f"{key}: expected an object")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise InputError(f"{key}.{unknown[0]}: unknown key")
    size = {k: value[k] for k in ("length", "width") if k in value}
    try:
        return Vehicle(**size)
    except InputError as exc:
        raise InputError(str(exc).replace("vehicle.", f"{key}.", 1)) from None
