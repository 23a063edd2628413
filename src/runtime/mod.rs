//! The multi-process runtime as `swarm run`, `swarm world` and `swarm agent` use it: the run
//! spec that reaches every agent, signal handling, the launcher that spawns and watches agent
//! processes, the agent process itself (`agent_process`, also the lean `mrv-agent`), and the
//! world side of a run.

pub mod agent_process;
pub mod launcher;
pub mod limits;
pub mod signals;
pub mod spec;
pub mod world_run;
