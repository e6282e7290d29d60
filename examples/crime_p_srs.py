"""P_SRS (CommonRoad-CriMe's collision probability from stochastic reachable sets) of one ego of a
CommonRoad scenario at one time step, per vehicle in reach and combined, on warpfrs (docs/crime.md).

    python examples/crime_p_srs.py [FILE.xml --ego ID --time-step N --device cpu --plot OUT.png]

Defaults: the US-101 test fixture, its ego 477 at time step 21 (frame 22 of the imported recording,
t = 2.2 s in `warpfrs assess`).
"""
import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from scenarios.crime import P_SRS, configuration  # noqa: E402

FIXTURE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures", "commonroad",
                       "USA_US101-20_2_T-1_cut.xml")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=FIXTURE)
    parser.add_argument("--ego", type=int, default=477)
    parser.add_argument("--time-step", type=int, default=21)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--plot", help="write the FRS figure of the combined value to this PNG")
    args = parser.parse_args()
    from commonroad.common.file_reader import CommonRoadFileReader

    scenario, _ = CommonRoadFileReader(args.scenario).open(lanelet_assignment=True)
    start = time.perf_counter()
    measure = P_SRS(configuration(scenario, args.ego), device=args.device)
    combined = measure.compute(None, args.time_step, verbose=False)
    seconds = time.perf_counter() - start
    vehicles = measure.assessed()
    for vehicle, p in zip(vehicles, measure.assessment.p_col["predicted"]):
        print(f"vehicle {vehicle}: P_col {p:.6f}")
    print(f"P_SRS (ego {args.ego}, time step {args.time_step}, {len(vehicles)} vehicles in reach): {combined:.6f}; "
          f"{seconds:.1f} s including the import, predictor and engine set-up")
    start = time.perf_counter()
    measure.compute(None, args.time_step, verbose=False)
    print(f"again: {time.perf_counter() - start:.2f} s")
    if args.plot:
        measure.visualize(args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
