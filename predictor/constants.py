"""The sample contract shared by the data pipeline, the models and the risk loop.

- History: `HISTORY` points `STEP` s apart, t - 2.0 .. t (25 Hz recordings downsampled by 5).
- Future and FRS steps: `HORIZON` points `DT` s apart, t + 0.4 .. t + 2.0; one future step is
  `FUTURE_EVERY` history steps.
- Neighbours: the `GRID_ROWS` x `GRID_COLS` grid of convolutional social pooling (Deo & Trivedi
  2018), cells `CELL` m long; columns are the left, own and right lane.
- Maneuvers: `MANEUVERS`, a sample's label being the index (`KEEP`, `LEFT`, `RIGHT`).
- The road: `FRAME_RATE`, highD's, of the simulated and the event recordings; `LANE_WIDTH`, the
  lane of the simulated highway and of the scripted events.
"""
HISTORY = 11          # points, t - 2.0 s .. t
STEP = 0.2            # s between history points
HORIZON = 5           # future points (FRS steps), t + 0.4 .. t + 2.0 s
DT = 0.4              # s between future points: the FRS step
FUTURE_EVERY = 2      # history steps per future step (DT / STEP)
GRID_ROWS = 13        # longitudinal cells of the neighbour grid
GRID_COLS = 3         # left, own, right lane
CELL = 4.572          # m, 15 ft
MANEUVERS = ("keep", "left", "right")
KEEP, LEFT, RIGHT = 0, 1, 2
FRAME_RATE = 25       # Hz, highD's recordings, the simulation's step and the events' recordings
LANE_WIDTH = 3.75     # m, a highway lane
INTEGER_LIMIT = 2 ** 53  # float64 holds every integer up to here: larger ids and labels would change
