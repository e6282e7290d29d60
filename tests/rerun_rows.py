"""Reading a Rerun recording back as data: rows per entity, values per time, road views and frames."""
import numpy as np


def seconds(stamp) -> float:
    """A value of the duration timeline ``t`` in s."""
    return stamp.total_seconds() if hasattr(stamp, "total_seconds") else stamp * 1e-9


def read_rows(path: str, blueprint: bool = False) -> dict:
    """Entity path -> rows ({column: value}, "static": bool) of the recording (or its blueprint)."""
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    out = {}
    for chunk in reader.stream(store=reader.blueprints()[0] if blueprint else None).to_chunks():
        columns = chunk.to_record_batch().to_pydict()
        for values in zip(*columns.values()):
            out.setdefault(chunk.entity_path, []).append(dict(zip(columns, values), static=chunk.is_static))
    return out


def at_times(rows: list, column: str) -> dict:
    """Assessment time (s, rounded to 1e-6) -> the batch of ``column`` logged then."""
    return {round(seconds(r["t"]), 6): r[column] for r in rows if not r["static"] and r.get(column)}


def image_of(row) -> np.ndarray:
    """(ny, nx, 4) uint8 RGBA of a logged ``Image`` row."""
    shape = row["Image:format"][0]
    return np.frombuffer(bytes(row["Image:buffer"][0]), np.uint8).reshape(shape["height"], shape["width"], 4)


def view_frame_points(rows, root: str, path: str, t: float) -> np.ndarray:
    """(n, 4, 2) corners of the boxes at ``path`` at time ``t`` in the road views' frame."""
    frame = rows[f"{root}/view"]
    move = at_times(frame, "Transform3D:translation")[t][0]
    flip = at_times(frame, "Transform3D:scale")[t][0]
    centres = np.array(at_times(rows[f"{root}/{path}"], "Boxes2D:centers")[t])
    half = np.array(at_times(rows[f"{root}/{path}"], "Boxes2D:half_sizes")[t])
    corners = centres[:, None] + half[:, None] * np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]])
    return (corners - np.array(move[:2])) / np.array(flip[:2])


def road_views(path: str) -> dict:
    """Road view -> (its name, contents, x range, y range) of the recording's blueprint."""
    rows = read_rows(path, blueprint=True)
    out = {}
    for p, r in rows.items():
        if r[0].get("ViewBlueprint:class_identifier") == ["2D"]:
            bounds = rows[f"{p}/VisualBounds2D"][0]["VisualBounds2D:range"][0]
            out[p] = (r[0]["ViewBlueprint:display_name"][0], rows[f"{p}/ViewContents"][0]["ViewContents:query"],
                      bounds["x_range"], bounds["y_range"])
    return out


def inside(points, x_range, y_range) -> bool:
    points = np.asarray(points).reshape(-1, 2)
    return bool(np.all((points[:, 0] >= x_range[0]) & (points[:, 0] <= x_range[1])
                       & (points[:, 1] >= y_range[0]) & (points[:, 1] <= y_range[1])))
