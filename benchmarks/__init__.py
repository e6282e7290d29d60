"""Benchmarks of warpfrs on the paper grid, run from the checkout (they are not installed).

    python -m benchmarks [--device auto|cpu|cuda|cuda:N] [--steps 5] [--repeat 5] [--vehicles 64] [--json OUT.json]

Modules:
    __main__          the runner: its options, checked, then `bench.run_bench`
    bench             every timed row, in one process, and the set-up the scripts share
    timing            wall, process and device time of a call
    peers             the sparse peers (scipy and torch CSR) of one step
    literal           Warp kernel of the paper-literal peer (box integral in every transfer thread)
    matrix            Warp kernel of the step's transition matrix as triplets, for the sparse peers
    profile_realtime  script: where a real-time call's time goes, kernel by kernel
    quick_check       script: the headline rows in under a minute of GPU time
    plan_scoring      script: `score` of many candidate plans against today's route
    confidence_cost   script: the real-time path with the predictor's confidence off and on
    scaleout          script: units per second of the looping commands, serially and on workers

The numbers, with the commands that produced them: RESULTS.md.
"""
