"""`warpfrs data ...`: simulated recordings, training samples and statistics (the data pipeline).

Handlers import heavy packages lazily.
"""
import argparse

from warpfrs.options import command_parser
from warpfrs.values import integer_option, max_processes, seed_option


def register(sub, command: str, help: str):
    """Add `warpfrs data generate | extract | stats | import-commonroad`."""
    data = command_parser(sub, command, help)
    data_sub = data.add_subparsers(dest="data_command", required=True)
    p = data_sub.add_parser(
        "generate", help="simulate highway traffic with highway-env, write highD-format recordings")
    p.add_argument("-o", "--out", required=True, help="output folder for NN_tracks.csv, ...")
    p.add_argument("--recordings", type=integer_option(1, 10_000), default=1, help="number of recordings (default 1)")
    p.add_argument("--minutes", type=float, default=15.0,
                   help="recorded minutes per recording (default 15)")
    p.add_argument("--seed", type=seed_option(), default=0, help="random seed (default 0)")
    p.add_argument("--jobs", type=integer_option(1, max_processes()), default=1,
                   help="recordings simulated in parallel (default 1)")
    p.add_argument("--regime", choices=("free", "congested"), default="free",
                   help="free: highD-like free flow, 2-3 lanes, trucks (default); congested: a "
                        "morning-peak queue like NGSIM US-101, 5 lanes, cars only")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a folder that is not empty, replacing its recordings")
    p.set_defaults(func=_generate)

    p = data_sub.add_parser("extract", help="training samples (NPZ) from highD-format recordings")
    p.add_argument("folders", nargs="+", metavar="DIR", help="folders of NN_tracks.csv, ...")
    p.add_argument("-o", "--out", required=True, help="output .npz file")
    p.add_argument("--split", choices=("train", "val", "test"),
                   help="keep the vehicles of this split only (80/10/10 by vehicle)")
    p.add_argument("--balance", action=argparse.BooleanOptionalAction, default=True,
                   help="equal numbers of keep / left / right samples (default on)")
    p.add_argument("--seed", type=seed_option(), default=0, help="seed of the split and the draw (default 0)")
    p.add_argument("--stride", type=integer_option(1, 10_000), default=1,
                   help="frames between sample times (default 1: every 25 Hz frame)")
    p.set_defaults(func=_extract)

    p = data_sub.add_parser(
        "stats", help="vehicle and lane-change statistics vs highD's figures, or side by side")
    p.add_argument("folders", nargs="+", metavar="DIR", help="folders of NN_tracks.csv, ...")
    p.add_argument("--compare", nargs="+", action="append", metavar="DIR", default=[],
                   help="another set of folders: print a table with one column per set "
                        "(speeds, accelerations, flow, lane changes); repeat for more sets")
    p.set_defaults(func=_stats)

    p = data_sub.add_parser(
        "import-commonroad",
        help="CommonRoad scenario files (e.g. NGSIM US-101) -> highD-format recordings")
    p.add_argument("paths", nargs="+", metavar="PATH",
                   help="CommonRoad XML files; recording NN is the NN-th (DIR/sources.csv)")
    p.add_argument("-o", "--out", required=True, help="output folder for NN_tracks.csv, ...")
    p.add_argument("--frame-rate", type=float, default=10.0,
                   help="output frame rate, Hz, a multiple of 5 up to 100 (default 10, the NGSIM rate)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the recordings already in the output folder")
    p.set_defaults(func=_import_commonroad)


def _generate(args) -> int:
    """Handler of `warpfrs data generate`."""
    from predictor.data.simulation.generate import generate

    results = generate(args.out, args.recordings, args.minutes, args.seed, args.jobs, args.regime,
                       args.overwrite)
    vehicles = sum(r["vehicles"] for r in results)
    crashes = sum(r["crashes"] for r in results)
    print(f"wrote {len(results)} recordings ({vehicles} vehicles, {crashes} crashes removed) "
          f"to {args.out}")
    return 0


def _extract(args) -> int:
    """Handler of `warpfrs data extract`: writes the NPZ atomically (no partial file on error)."""
    import numpy as np

    from predictor.constants import MANEUVERS
    from predictor.data.samples import extract
    from warpfrs.outputs import atomic_write, check_output

    out = check_output(args.out if args.out.endswith(".npz") else args.out + ".npz", "-o", ".npz",
                       inputs=args.folders)
    arrays = extract(args.folders, split=args.split, balance=args.balance, seed=args.seed,
                     stride=args.stride)
    with atomic_write(out) as fh:
        np.savez(fh, **arrays)
    counts = np.bincount(arrays["label"], minlength=len(MANEUVERS))
    print(f"wrote {len(arrays['label'])} samples to {out} ("
          + ", ".join(f"{name} {c}" for name, c in zip(MANEUVERS, counts)) + ")")
    return 0


def _stats(args) -> int:
    """Handler of `warpfrs data stats`: the table of ``stats.summarise`` next to highD's figures,
    or with ``--compare`` one column per set of folders."""
    from predictor.data.stats import format_comparison, format_summary, label, summarise

    if not args.compare:
        print(format_summary(summarise(args.folders)))
        return 0
    sets = [args.folders, *args.compare]
    print(format_comparison([(label(folders), summarise(folders)) for folders in sets]))
    return 0


def _import_commonroad(args) -> int:
    """Handler of `warpfrs data import-commonroad`: one line on stderr per file or track left out."""
    import sys

    from predictor.data.commonroad.importer import import_files

    def report(path, reason):
        from tqdm import tqdm

        tqdm.write(f"warpfrs data import-commonroad: {path}: {reason}", file=sys.stderr)

    done = import_files(args.paths, args.out, args.frame_rate, args.overwrite, report)
    total = {k: sum(getattr(r, k) for _, _, r in done)
             for k in ("vehicles", "no_trajectory", "too_short", "off_road")}
    implausible = sum(len(r.implausible) for _, _, r in done)
    print(f"wrote {len(done)} of {len(args.paths)} files as recordings ({total['vehicles']} "
          f"vehicles) to {args.out}; left out: {total['no_trajectory']} obstacles without a "
          f"trajectory, {total['too_short']} tracks too short, {total['off_road']} vehicles off "
          f"the road, {implausible} implausible tracks")
    return 0
