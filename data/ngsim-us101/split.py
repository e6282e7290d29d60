"""Split the converted NGSIM US-101 recordings by file into train/, val/ and test/ (README.md).

Usage: python data/ngsim-us101/split.py ALL

ALL is the folder ``warpfrs data import-commonroad`` wrote (recording NN = scenario USA_US101-N).
The recordings are grouped by their number of lanes (5 or 6, from the recordingMeta markings) and
taken in order of N within each group; counting from 0, position p goes to val when p % 5 == 1,
to test when p % 5 == 3, to train otherwise. Each split folder gets the three files of its
recordings and its rows of sources.csv.
"""
import csv
import os
import shutil
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SPLIT_OF_POSITION = {1: "val", 3: "test"}  # p % 5 -> split; the rest train


def lanes(folder: str, number: str) -> int:
    """Lanes of the lower carriageway (the one with the vehicles) of recording ``number``."""
    with open(os.path.join(folder, f"{number}_recordingMeta.csv"), newline="") as fh:
        row = next(csv.DictReader(fh))
    return len(row["lowerLaneMarkings"].split(";")) - 1


def assign(folder: str, sources: list[dict]) -> dict:
    """Recording number (NN) -> split name."""
    groups = {}
    for row in sorted(sources, key=lambda r: int(r["recording"])):
        groups.setdefault(lanes(folder, row["recording"]), []).append(row["recording"])
    return {number: SPLIT_OF_POSITION.get(p % 5, "train")
            for members in groups.values() for p, number in enumerate(members)}


def main(folder: str) -> None:
    with open(os.path.join(folder, "sources.csv"), newline="") as fh:
        sources = list(csv.DictReader(fh))
    split = assign(folder, sources)
    for name in ("train", "val", "test"):
        out = os.path.join(HERE, name)
        os.makedirs(out, exist_ok=True)
        rows = [r for r in sources if split[r["recording"]] == name]
        for row in rows:
            for kind in ("tracks", "tracksMeta", "recordingMeta"):
                file = f"{row['recording']}_{kind}.csv"
                shutil.copyfile(os.path.join(folder, file), os.path.join(out, file))
        with open(os.path.join(out, "sources.csv"), "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(sources[0]), lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
        print(f"{name}: " + " ".join(r["recording"] for r in rows))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__.strip().splitlines()[2])
    main(sys.argv[1])
