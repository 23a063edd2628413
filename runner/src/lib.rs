//! Runs a scenario into an output folder.
//!
//! - [`scenario_source`]: a scenario from a built-in name or a TOML file, with `--set`,
//!   `--seed`, `--noise`, `--initial` and variants resolved.
//! - [`engine`]: the in-process reference engine (`swarm sim`, Monte Carlo): the world and every
//!   agent in one process, over the same step functions the processes run.
//! - [`world_process`]: the world process (`swarm run`, `swarm world`, Monte Carlo's process
//!   runs): the same world over agent processes through `runtime`'s link, lockstep or real
//!   time, one run or a session of runs on the same agents, and its summary.
//! - [`replay`]: `swarm replay`'s checks: the schedule of a variant, every replayed frame
//!   against the recorded one, the replay's files against the run's.
//!
//! Limits: the math is `model`'s, `world`'s and `agents`'; the transport `runtime`'s and
//! `remote`'s; the files `outputs`' and the live sinks `live`'s. Nothing here parses flags.

pub mod engine;
pub mod replay;
pub mod scenario_source;
pub mod world_process;
