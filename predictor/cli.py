"""`warpfrs predictor ...` subcommands (training, evaluation). Handlers import torch lazily."""
import argparse
import json

from warpfrs.errors import InputError
from warpfrs.options import add_device, command_parser, flags_for
from warpfrs.outputs import atomic_write, check_output
from warpfrs.values import integer_option, max_processes, seed_option

MODEL_NAMES = ("lc-lstm", "a-lstm", "cs-lstm")  # = predictor.models.MODELS, without importing torch


def _arrays(files, folders, split: str, balance: bool, seed: int) -> list[tuple[dict, str]]:
    """(arrays, source name) of each samples.npz file and, extracted on the fly as `warpfrs data
    extract` does (`split` "all": every vehicle), of the highD-format folders together."""
    from predictor.data.samples import extract
    from predictor.models.inputs import read_samples

    out = [(read_samples(f), f) for f in files or ()]
    if folders:
        out.append((extract(folders, split=None if split == "all" else split, balance=balance, seed=seed),
                    " ".join(folders)))
    return out


def _load_batch(args):
    """The samples of --data FILE or, extracted on the fly, of --highd DIR..."""
    from predictor.models.inputs import Batch

    arrays, source = _arrays([args.data] if args.data else None, args.highd, args.split, args.balance, args.seed)[0]
    return Batch.from_arrays(arrays, source=source)


def _training_sets(args, cfg):
    """(training batch, validation batch) of train's --data / --highd and --val / --val-highd;
    without a validation source, cfg.val_fraction of the training vehicles (of every source) are held out."""
    import numpy as np

    from predictor.models.inputs import Batch, vehicle_groups
    from predictor.train import split_by_vehicle

    if not (args.data or args.highd):
        raise InputError("no training data: give --data FILE... and/or --highd DIR...")
    train = _arrays(args.data, args.highd, args.split, args.balance, args.seed)
    data = Batch.cat([Batch.from_arrays(a, source=src) for a, src in train])
    if args.val or args.val_highd:
        val = _arrays(args.val, args.val_highd, args.val_split, args.balance, args.seed)
        return data, Batch.cat([Batch.from_arrays(a, source=src) for a, src in val])
    groups, offset = [], 0  # vehicle ids per source, disjoint across sources (recording ids may repeat)
    for arrays, src in train:
        g = vehicle_groups(arrays, src)
        groups.append(g + offset)
        offset += int(g.max()) + 1 if len(g) else 0
    tr, va = split_by_vehicle(np.concatenate(groups), cfg.val_fraction, cfg.seed)
    print(f"no --val: holding out {len(va)} samples of {cfg.val_fraction:.0%} of the vehicles")
    return data[tr], data[va]


def cmd_train(args) -> int:
    """Train one model (from scratch or, with --init, from a checkpoint) and write its checkpoint."""
    import time

    import torch

    from predictor.models import checkpoint
    from predictor.train import TrainConfig, resolve_device, train

    check_output(args.out, "--out", ".pt", inputs=[*(args.data or ()), *(args.val or ()), args.init])
    if args.variance_rule and args.model != "a-lstm":
        raise InputError("--variance-rule applies to --model a-lstm only")
    with flags_for("epochs", "batch_size", "patience", "lr", "device"):
        cfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, patience=args.patience, lr=args.lr,
                          time_limit=args.time_limit, seed=args.seed)
        device = resolve_device(args.device)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    init = checkpoint.load(args.init, args.model, device)[0] if args.init else None
    data, val = _training_sets(args, cfg)
    overrides = {"variance_rule": args.variance_rule} if args.variance_rule else {}
    start = time.monotonic()
    model, history = train(args.model, data, val, cfg, device, overrides, init=init)
    seconds = time.monotonic() - start
    meta = {"data": args.data or [], "highd": args.highd or [], "val": args.val or [],  # as given on the command line
            "val_highd": args.val_highd or [], "init": args.init,
            "extract": {"split": args.split, "val_split": args.val_split, "balance": args.balance, "seed": args.seed},
            "train_samples": len(data), "val_samples": len(val),
            "train_config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}, "device": str(device),
            "threads": torch.get_num_threads(), "seconds": seconds, "history": history}
    with atomic_write(args.out) as fh:
        checkpoint.save(model, fh, meta)
    best = min(history, key=lambda h: h["val_loss"])
    kept = " (the initial model: no epoch improved on it)" if best["epoch"] == 0 else f" (epoch {best['epoch']})"
    print(f"{args.model}: {len(history) - (init is not None)} epoch(s) in {seconds:.0f} s on {device}, "
          f"best val loss {best['val_loss']:.4f}{kept}; wrote {args.out}")
    return 0


def cmd_eval(args) -> int:
    """Table I and calibration of A-LSTM (LC + A) against CS-LSTM, and LC-LSTM's maneuver accuracy, on one
    test split; with --lane-changes also LC-LSTM's detection lead on the recordings' lane changes."""
    from predictor.api import DEFAULT_A, DEFAULT_CS, DEFAULT_LC, Predictor
    from predictor.evaluate import evaluate, format_maneuvers, format_table, maneuver_scores
    from predictor.models import checkpoint
    from predictor.train import resolve_device

    if args.json:
        check_output(args.json, "--json", ".json")
    if args.lane_changes and not args.highd:
        raise InputError("--lane-changes needs --highd DIR... (the recordings whose lane changes are assessed)")
    with flags_for("device"):
        device = resolve_device(args.device)
    lc_path, a_path, cs_path = args.lc_lstm or DEFAULT_LC, args.a_lstm or DEFAULT_A, args.cs_lstm or DEFAULT_CS
    predictor = Predictor.load(lc_path, a_path, device)
    if args.variance_rule:
        predictor = Predictor(predictor.lc, predictor.accel.with_variance_rule(args.variance_rule), device)
    cs = checkpoint.load(cs_path, "cs-lstm", device)[0]
    data = _load_batch(args)
    if len(data) == 0:
        raise InputError("no samples to evaluate")
    a_m = evaluate(predictor.position_mixture, data, device=device)
    cs_m = evaluate(cs.position_mixture, data, device=device)
    lc_m = maneuver_scores(predictor.lc.probs, data, device=device)
    print(f"A-LSTM: {lc_path} + {a_path} (variance rule {predictor.accel.cfg.variance_rule}); CS-LSTM: {cs_path}")
    print(format_table(a_m, cs_m, len(data)))
    print()
    print(format_maneuvers(lc_m))
    out = {"a_lstm": a_m.table(), "cs_lstm": cs_m.table(), "samples": len(data),
           "calibration": {name: {"inside_1sigma": m.inside_1sigma, "inside_2sigma": m.inside_2sigma}
                           for name, m in (("a_lstm", a_m), ("cs_lstm", cs_m))},
           "lc_lstm": lc_m.table()}
    if args.lane_changes:
        from predictor.data.samples import load_scenes
        from predictor.lane_changes import detect, format_detections, split_vehicles, summarise

        scenes = load_scenes(args.highd)
        vehicles = None if args.split == "all" else split_vehicles(scenes, args.split, args.seed)
        changes = detect(scenes, predictor.lc.probs, vehicles, device=device)
        print()
        print(format_detections(changes))
        out["lane_changes"] = summarise(changes)
    if args.json:
        with atomic_write(args.json, "w") as f:
            json.dump(out, f, indent=2)
        print(f"wrote {args.json}")
    return 0


def register(sub, command: str, help: str):
    """Add `warpfrs predictor train | eval`."""
    pred = command_parser(sub, command, help)
    psub = pred.add_subparsers(dest="predictor_command", required=True, metavar="COMMAND")

    t = psub.add_parser("train", help="train one model (Adam, early stopping), or fine-tune one (--init), and "
                                      "write a checkpoint")
    t.add_argument("--data", nargs="+", metavar="FILE", help="training samples.npz file(s) (docs/data.md)")
    t.add_argument("--highd", nargs="+", metavar="DIR",
                   help="training samples extracted on the fly from highD-format recordings (with --data: both)")
    t.add_argument("--split", default="train", choices=("train", "val", "test", "all"),
                   help="with --highd: the vehicles of this split of `warpfrs data extract` (default train; "
                        "all: every vehicle, for folders that are a split already)")
    t.add_argument("--model", required=True, choices=MODEL_NAMES)
    t.add_argument("--init", metavar="CHECKPOINT",
                   help="fine-tune: start from this --model checkpoint's weights and input statistics")
    t.add_argument("--val", nargs="+", metavar="FILE",
                   help="validation samples.npz file(s) (default, without --val-highd: 10%% of the training vehicles)")
    t.add_argument("--val-highd", nargs="+", metavar="DIR", help="validation samples extracted on the fly")
    t.add_argument("--val-split", default="val", choices=("train", "val", "test", "all"),
                   help="with --val-highd: the vehicles of this split (default val)")
    t.add_argument("--balance", action=argparse.BooleanOptionalAction, default=True,
                   help="with --highd / --val-highd: equal numbers of keep / left / right samples (default on)")
    t.add_argument("--epochs", type=integer_option(1, 100_000), default=20,
                   help="at most this many epochs (default 20)")
    t.add_argument("--batch-size", type=integer_option(1, 1_000_000), default=128,
                   help="samples per step (default 128)")
    t.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3, the paper's)")
    t.add_argument("--patience", type=integer_option(1, 100_000), default=2,
                   help="epochs without validation gain before stopping")
    t.add_argument("--time-limit", type=float, help="minutes; stop after validating once exceeded")
    t.add_argument("--variance-rule", choices=("paper", "accumulate"),
                   help="a-lstm only: position variance rule (default accumulate, or --init's)")
    add_device(t)
    t.add_argument("--threads", type=integer_option(1, max_processes()), help="torch CPU threads (default: torch's)")
    t.add_argument("--seed", type=seed_option(), default=0,
                   help="seed of the training and, with --highd, of the split and the draw (default 0)")
    t.add_argument("-o", "--out", required=True, help="checkpoint file to write (.pt)")
    t.set_defaults(func=cmd_train)

    e = psub.add_parser("eval", help="Table I (RMSE, ADE, FDE, NLL) and calibration, A-LSTM vs CS-LSTM; "
                                     "LC-LSTM's maneuver accuracy and (--lane-changes) detection lead")
    src = e.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="test samples.npz")
    src.add_argument("--highd", nargs="+", metavar="DIR", help="highD-format recordings, extracted on the fly")
    e.add_argument("--split", default="test", choices=("train", "val", "test", "all"),
                   help="with --highd: the vehicles of this split of `warpfrs data extract` (default test)")
    e.add_argument("--balance", action=argparse.BooleanOptionalAction, default=True,
                   help="with --highd: equal numbers of keep / left / right samples (default on)")
    e.add_argument("--seed", type=seed_option(), default=0,
                   help="with --highd: seed of the split and the draw (default 0)")
    e.add_argument("--lc-lstm", help="LC-LSTM checkpoint (default: the shipped predictor/weights/lc_lstm.pt)")
    e.add_argument("--a-lstm", help="A-LSTM checkpoint (default: the shipped predictor/weights/a_lstm.pt)")
    e.add_argument("--cs-lstm", help="CS-LSTM checkpoint (default: the shipped predictor/weights/cs_lstm.pt)")
    add_device(e)
    e.add_argument("--variance-rule", choices=("paper", "accumulate"),
                   help="propagate A-LSTM's accelerations with this rule (default: the one it was trained with)")
    e.add_argument("--lane-changes", action="store_true",
                   help="with --highd: also LC-LSTM's detection lead before each lane change of the split's vehicles")
    e.add_argument("--json", help="also write {a_lstm: {rmse, ade, fde, nll}, cs_lstm: {...}, lc_lstm: {...}, "
                                  "lane_changes: {...}} here")
    e.set_defaults(func=cmd_eval)
