"""The scenario commands of `warpfrs`, one module per command family: `events` (cutin, rearend,
sweep), `assess`, `calibrate`, `sequences`, `traffic`, `guard`; `common` holds the options and model
recipes they share.

Imports are at the top of each module except three that take seconds each and serve only some runs
or only after the inputs are checked: `predictor.api` (torch), `scenarios.rerun_log` (rerun-sdk)
and `predictor.data.simulation.generate` (highway-env); they are imported where they are used, so
that a command's `--help` and its refused inputs cost none of them.

Each module's `register(sub, command, help)` adds a command's parser (`warpfrs.cli.COMMANDS`).
"""
