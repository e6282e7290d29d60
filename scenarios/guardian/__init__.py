"""A safety guardian in closed loop: seeded highway-env episodes in which a nominal driver (the
library's IDM + MOBIL) drives the ego and a safety system (none, a TTC rule, the Markov P_col,
the predicted P_col) supervises it every 0.2 s, taking the lowest-risk candidate plan when the
nominal plan's risk is above its threshold (`warpfrs guard`; docs/guard.md).

Modules: `episodes` (the traffic and its hazards), `candidates` (the ego's plans), `systems` (the
safety systems), `loop` (one episode under one system), `metrics` (the rows of a sweep), `run`
(the execution layer's units)."""
