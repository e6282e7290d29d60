"""`warpfrs predictor ...` subcommands (training, evaluation). Handlers import torch lazily."""
import argparse
import json
import os

from warpfrs.cli import add_device, command_parser, flags_for
from warpfrs.errors import InputError
from warpfrs.outputs import atomic_write, check_output

MODEL_NAMES = ("lc-lstm", "a-lstm", "cs-lstm")  # = predictor.models.MODELS, without importing torch


def _load_batch(args):
    """The samples of --data FILE or, extracted on the fly, of --highd DIR..."""
    from predictor.models.inputs import Batch, read_samples

    if args.data:
        return Batch.from_arrays(read_samples(args.data), source=args.data)
    from predictor.data.samples import extract

    split = None if args.split == "all" else args.split
    arrays = extract(args.highd, split=split, balance=args.balance, seed=args.seed)
    return Batch.from_arrays(arrays, source=" ".join(args.highd))


def cmd_train(args) -> int:
    """Train one model and write its checkpoint."""
    import time

    import torch

    from predictor.models import checkpoint
    from predictor.models.inputs import Batch, read_samples, vehicle_groups
    from predictor.train import TrainConfig, resolve_device, split_by_vehicle, train

    check_output(args.out, "--out", ".pt", inputs=[args.data, args.val])
    if args.variance_rule and args.model != "a-lstm":
        raise InputError("--variance-rule applies to --model a-lstm only")
    with flags_for("epochs", "batch_size", "patience", "device"):
        cfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, patience=args.patience,
                          time_limit=args.time_limit, seed=args.seed)
        device = resolve_device(args.device)
    if args.threads is not None:
        if args.threads < 1:
            raise InputError(f"--threads: must be at least 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    arrays = read_samples(args.data)
    data = Batch.from_arrays(arrays, source=args.data)
    if args.val:
        val = Batch.from_arrays(read_samples(args.val), source=args.val)
    else:
        tr, va = split_by_vehicle(vehicle_groups(arrays, args.data), cfg.val_fraction, cfg.seed)
        data, val = data[tr], data[va]
        print(f"no --val: holding out {len(val)} samples of {cfg.val_fraction:.0%} of the vehicles")
    overrides = {"variance_rule": args.variance_rule} if args.variance_rule else {}
    start = time.monotonic()
    model, history = train(args.model, data, val, cfg, device, overrides)
    seconds = time.monotonic() - start
    meta = {"data": os.path.abspath(args.data), "train_samples": len(data), "val_samples": len(val),
            "train_config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}, "device": str(device),
            "threads": torch.get_num_threads(), "seconds": seconds, "history": history}
    with atomic_write(args.out) as fh:
        checkpoint.save(model, fh, meta)
    best = min(h["val_loss"] for h in history)
    print(f"{args.model}: {len(history)} epoch(s) in {seconds:.0f} s on {device}, best val loss {best:.4f}; "
          f"wrote {args.out}")
    return 0


def cmd_eval(args) -> int:
    """Table I and calibration of A-LSTM (LC + A) against CS-LSTM on one test split."""
    from predictor.api import DEFAULT_A, DEFAULT_CS, DEFAULT_LC, Predictor
    from predictor.evaluate import evaluate, format_table
    from predictor.models import checkpoint
    from predictor.train import resolve_device

    if args.json:
        check_output(args.json, "--json", ".json")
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
    print(f"A-LSTM: {lc_path} + {a_path} (variance rule {predictor.accel.cfg.variance_rule}); CS-LSTM: {cs_path}")
    print(format_table(a_m, cs_m, len(data)))
    if args.json:
        out = {"a_lstm": a_m.table(), "cs_lstm": cs_m.table(), "samples": len(data),
               "calibration": {name: {"inside_1sigma": m.inside_1sigma, "inside_2sigma": m.inside_2sigma}
                               for name, m in (("a_lstm", a_m), ("cs_lstm", cs_m))}}
        with atomic_write(args.json, "w") as f:
            json.dump(out, f, indent=2)
        print(f"wrote {args.json}")
    return 0


def register(sub, command: str, help: str):
    """Add `warpfrs predictor train | eval`."""
    pred = command_parser(sub, command, help)
    psub = pred.add_subparsers(dest="predictor_command", required=True, metavar="COMMAND")

    t = psub.add_parser("train", help="train one model (Adam, lr 1e-3, early stopping) and write a checkpoint")
    t.add_argument("--data", required=True, help="training samples.npz (issue 3's contract)")
    t.add_argument("--model", required=True, choices=MODEL_NAMES)
    t.add_argument("--val", help="validation samples.npz (default: 10%% of the training vehicles)")
    t.add_argument("--epochs", type=int, default=20, help="at most this many epochs (default 20)")
    t.add_argument("--batch-size", type=int, default=128, help="samples per step (default 128)")
    t.add_argument("--patience", type=int, default=2, help="epochs without validation gain before stopping")
    t.add_argument("--time-limit", type=float, help="minutes; stop after validating once exceeded")
    t.add_argument("--variance-rule", choices=("paper", "accumulate"),
                   help="a-lstm only: position variance rule (default accumulate)")
    add_device(t)
    t.add_argument("--threads", type=int, help="torch CPU threads (default: torch's)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("-o", "--out", required=True, help="checkpoint file to write (.pt)")
    t.set_defaults(func=cmd_train)

    e = psub.add_parser("eval", help="Table I (RMSE, ADE, FDE, NLL) and calibration, A-LSTM vs CS-LSTM")
    src = e.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="test samples.npz")
    src.add_argument("--highd", nargs="+", metavar="DIR", help="highD-format recordings, extracted on the fly")
    e.add_argument("--split", default="test", choices=("train", "val", "test", "all"),
                   help="with --highd: the vehicles of this split of `warpfrs data extract` (default test)")
    e.add_argument("--balance", action=argparse.BooleanOptionalAction, default=True,
                   help="with --highd: equal numbers of keep / left / right samples (default on)")
    e.add_argument("--seed", type=int, default=0, help="with --highd: seed of the split and the draw (default 0)")
    e.add_argument("--lc-lstm", help="LC-LSTM checkpoint (default: the shipped predictor/weights/lc_lstm.pt)")
    e.add_argument("--a-lstm", help="A-LSTM checkpoint (default: the shipped predictor/weights/a_lstm.pt)")
    e.add_argument("--cs-lstm", help="CS-LSTM checkpoint (default: the shipped predictor/weights/cs_lstm.pt)")
    add_device(e)
    e.add_argument("--variance-rule", choices=("paper", "accumulate"),
                   help="propagate A-LSTM's accelerations with this rule (default: the one it was trained with)")
    e.add_argument("--json", help="also write {a_lstm: {rmse, ade, fde, nll}, cs_lstm: {...}} here")
    e.set_defaults(func=cmd_eval)
