"""highway-env playback of an event with both approaches' P_col drawn on the frames (headless).

The two cars are placed on a three-lane highway-env road at every frame from the event's analytic
motion (they are not simulated). highway-env's lanes are 4 m wide with lane 0 leftmost and y
growing to the right, so the road-frame lateral position y (m, left-positive, markings ``bounds``)
maps to ``(bounds[-1] - y) * 4 / lane_width - 2``; lengths along the road are kept. The P_col shown
at time t is that of the latest assessment at or before t.
"""
import os

import numpy as np

from warpfrs.errors import InputError

FPS = 10                 # frames per second of the playback
TAIL = 0.6               # s shown after the crash
HE_LANE_WIDTH = 4.0      # m, highway-env's lane width
BAR_COLOURS = {"predicted": (30, 120, 220), "markov": (240, 140, 20), "markov_measured": (150, 80, 200)}


def _env(lanes: int):
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers the environments)

    env = gym.make("highway-v0", render_mode="rgb_array",
                   config={"lanes_count": lanes, "vehicles_count": 0, "screen_width": 720,
                           "screen_height": 200, "scaling": 6.0, "centering_position": [0.35, 0.5],
                           "show_trajectories": False})
    env.reset(seed=0)
    return env.unwrapped


def _place(vehicle, event, motion, t: float) -> None:
    m = motion(t)
    (x, y), (vx, vy) = m.position[0], m.velocity[0]
    scale = HE_LANE_WIDTH / event.lane_width
    vehicle.position = np.array([x, (event.bounds[-1] - y) * scale - HE_LANE_WIDTH / 2])
    vehicle.heading = float(np.arctan2(-vy * scale, vx))
    vehicle.speed = float(np.hypot(vx, vy))


def _annotate(frame: np.ndarray, t: float, result):
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    done = np.flatnonzero(result.times <= t + 1e-9)
    i = done[-1] if len(done) else 0
    crashed = t >= result.crash_time
    draw.text((8, 6), f"t = {t:4.1f} s" + ("   CRASH" if crashed else ""), fill=(200, 0, 0) if crashed else (0, 0, 0))
    for row, (name, p_col) in enumerate(result.p_col.items()):
        y = 24 + 16 * row
        value = p_col[i]
        draw.rectangle([110, y, 310, y + 10], outline=(0, 0, 0))
        if np.isfinite(value):
            draw.rectangle([110, y, 110 + int(200 * value), y + 10], fill=BAR_COLOURS.get(name, (90, 90, 90)))
        draw.line([150, y - 2, 150, y + 12], fill=(200, 0, 0))                      # the 20% mark
        draw.text((8, y - 1), name, fill=(0, 0, 0))
        draw.text((318, y - 1), f"P_col {value:5.1%}" if np.isfinite(value) else "P_col  n/a", fill=(0, 0, 0))
    return image


def check_render(out: str) -> None:
    """InputError unless ``--render`` may write ``out``: a .gif file (``check_output``) or a folder that
    is new or holds no frames yet, so that frames of two events never mix."""
    from warpfrs.outputs import check_output

    if out.endswith(".gif"):
        check_output(out, "--render", ".gif")
    elif os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"--render {out}: exists and is not a folder (name a .gif for one file)")
    elif os.path.isdir(out) and any(n.startswith("frame_") for n in os.listdir(out)):
        raise InputError(f"--render {out}: already holds frames; name a new or empty folder")
    elif not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise InputError(f"--render: folder {os.path.dirname(os.path.abspath(out))} does not exist")


def render(out: str, event, result) -> None:
    """Write the playback to ``out`` (checked by ``check_render``): a .gif, or a folder of PNG frames."""
    from highway_env.vehicle.kinematics import Vehicle

    from warpfrs.outputs import atomic_write

    check_render(out)
    as_gif = out.endswith(".gif")
    if not as_gif:
        os.makedirs(out, exist_ok=True)
    env = _env(len(event.bounds) - 1)
    cars = {}
    for who, colour in (("ego", (50, 200, 0)), ("other", (200, 0, 150))):
        car = Vehicle(env.road, [0.0, 0.0], 0.0, 0.0)
        car.LENGTH, car.WIDTH, car.color = event.length, event.width, colour
        cars[who] = car
    env.road.vehicles = list(cars.values())
    env.vehicle = env.controlled_vehicles[0] = cars["ego"]
    images = []
    for t in np.arange(0.0, result.crash_time + TAIL, 1.0 / FPS):
        for who, car in cars.items():
            _place(car, event, getattr(event, who), t)
        images.append(_annotate(env.render(), t, result))
    env.close()
    if as_gif:
        with atomic_write(out) as fh:
            images[0].save(fh, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / FPS),
                           loop=0)
    else:
        for n, image in enumerate(images):
            image.save(os.path.join(out, f"frame_{n:04d}.png"))
