"""`warpfrs guard`: safety systems supervising a nominal driver in closed-loop highway-env episodes."""
import time

from scenarios import execution
from scenarios.commands.common import OUTPUTS, check_outputs, finish, models, run_inputs
from scenarios.execution import add_arguments as add_execution_args
from scenarios.grids import CHOICES, select_grid
from scenarios.guardian import metrics, persistence
from scenarios.guardian.episodes import draw
from scenarios.guardian.run import parse_plan, summarize, units
from scenarios.guardian.systems import DEFAULT_THRESHOLDS, RISK_SYSTEMS, SYSTEMS
from scenarios.sweep import write_json
from warpfrs import Inputs
from warpfrs.errors import InputError
from warpfrs.options import add_device, command_parser
from warpfrs.values import integer_option, seed_option

HAZARDS, CLEAN = 4, 2   # default episodes: what this 2-core CPU runs in about 20 minutes (docs/guard.md)
MAX_EPISODES = 10_000   # of each kind in one run (a long night of a GPU at the default systems)


def register(sub, command: str, help: str) -> None:
    g = command_parser(sub, command, help)
    g.epilog = ("Every 0.2 s each system decides whether the nominal driver (highway-env's IDM + MOBIL) drives "
                "or one of its plans does; each system runs at every threshold of its sweep on the same seeded "
                "episodes (docs/guard.md).")
    g.add_argument("--episodes", type=integer_option(1, MAX_EPISODES), default=HAZARDS,
                   help=f"hazard episodes (default {HAZARDS})")
    g.add_argument("--clean", type=integer_option(1, MAX_EPISODES), default=CLEAN,
                   help=f"hazard-free episodes (default {CLEAN})")
    g.add_argument("--seed", type=seed_option(), default=0, help="seed of every episode (default 0)")
    g.add_argument("--systems", default=",".join(SYSTEMS), help=f"comma-separated (default {','.join(SYSTEMS)})")
    defaults = "; ".join(f"{n} {','.join(f'{t:g}' for t in v)}" for n, v in DEFAULT_THRESHOLDS.items() if n != "none")
    g.add_argument("--thresholds", nargs="+", metavar="SYSTEM=V,V",
                   help=f"a system's sweep, e.g. ttc=1,2 predicted=0.1,0.3 (TTC in s, the others' P_col; "
                        f"default {defaults})")
    g.add_argument("--grid", default="braking", help=f"{' | '.join(c for c in CHOICES if c != 'auto')} | "
                                                     f"FILE.json (default braking: braking leaders slow below the "
                                                     f"moving grid's 20 m/s and fall 18 m behind its frame); the "
                                                     f"inputs reach -9 m/s^2 (Inputs.braking)")
    add_device(g)
    for flag in OUTPUTS:
        g.add_argument(f"--{flag}", help=OUTPUTS[flag][1])
    g.add_argument("--rerun-episode", metavar="KEY",
                   help="the episode --rerun records under the first P_col system of --systems at its smallest "
                        "threshold, e.g. cutin-0000 (default: the first hazard episode in which it intervenes)")
    g.add_argument("--lc-lstm", help="LC-LSTM checkpoint (default: the shipped weights)")
    g.add_argument("--a-lstm", help="A-LSTM checkpoint (default: the shipped weights)")
    add_execution_args(g)
    g.set_defaults(func=run)


def run(args) -> int:
    """The episodes as units of ``scenarios.execution``, the summary, the outputs."""
    check_outputs(args)
    options = execution.Options.from_args(args)
    hazards, clean = args.episodes, args.clean
    plan = parse_plan(args.systems, args.thresholds)
    episodes = draw(hazards, clean, args.seed)
    if args.grid == "auto":
        raise InputError("--grid: auto picks by recorded speeds; name a grid (braking, the default)")
    recorded = _recorded(args, episodes, plan)
    recipes = models(args, select_grid(args.grid), options, Inputs.braking(), persistence.CONSTRAINTS)
    config = {"command": "guard", "seed": args.seed, "plan": plan, "grid": recipes.grid.as_dict(),
              "inputs": recipes.inputs.as_dict(), "persistence": persistence.settings(),
              "predictor": recipes.predictor}
    start = time.perf_counter()
    report = execution.run(units(recipes, plan, episodes), config, options, "episodes", inputs=run_inputs((), recipes))
    record = summarize(episodes, report.results, plan) if report.results else None
    if record is not None:
        record["seconds"] = round(time.perf_counter() - start, 1)
        print(f"guard: {sum(e.hazard for e in episodes)} hazard and {sum(not e.hazard for e in episodes)} "
              f"hazard-free episodes, {record['seconds']:.0f} s")
        print(metrics.format_table(record["systems"]))

    def plot(path):
        from scenarios.plots import guard_figure

        guard_figure(path, record["systems"], f"Guardians in closed loop: {hazards} hazard, {clean} hazard-free "
                                              f"episodes (seed {args.seed})")

    def rerun(path):
        from scenarios.guardian.loop import run_episode
        from scenarios.guardian.recording import write_episode
        from scenarios.guardian.run import build_systems

        episode, name, threshold = recorded
        episode = episode or intervened_episode(episodes, report.results, name, threshold, plan)
        outcome = run_episode(episode, build_systems(recipes, [name])[name], (threshold,), keep_frames=True)[0]
        write_episode(path, episode, name, threshold, outcome.frames)

    return finish(report, "guard", options.out, [(args.json, lambda path: write_json(path, record)),
                                                 (args.plot, plot), (args.rerun, rerun)])


def _recorded(args, episodes: list, plan: dict):
    """(episode, system, threshold) of --rerun (episode None without --rerun-episode: ``intervened_episode``
    picks it after the run), None without --rerun; InputError for an unknown key or no P_col system."""
    if not args.rerun:
        return None
    risky = [n for n in plan if n in RISK_SYSTEMS]
    if not risky:
        raise InputError(f"--rerun: records the candidates of a P_col system; add one of {', '.join(RISK_SYSTEMS)} "
                         "to --systems")
    keys = {e.key: e for e in episodes}
    key = args.rerun_episode
    if key is not None and key not in keys:
        raise InputError(f"--rerun-episode: {key!r} is not an episode of this run (e.g. {next(iter(keys))})")
    return keys.get(key), risky[0], min(plan[risky[0]])


def intervened_episode(episodes: list, results: dict, name: str, threshold: float, plan: dict):
    """The first hazard episode in which ``name`` intervened at ``threshold`` (so that the recording
    shows candidates), else the first hazard episode, else the first episode."""
    column = plan[name].index(threshold)
    hazards = [e for e in episodes if e.hazard] or episodes
    acted = [e for e in hazards if e.key in results and results[e.key]["runs"][name][column]["interventions"]]
    return (acted or hazards)[0]
