//! The process transport of a run: everything that knows agents are processes.
//!
//! Role: the world's [`process_link::ProcessLink`] (lockstep exchange over iceoryx2, per-agent
//! presence, deaths, silences and drops) and its real-time collection ([`realtime`]); the agent
//! process ([`agent_process`], which `swarm agent` and the lean `mrv-agent` run) over its loop
//! ([`agent_loop`], the same `Agent::tick` as the in-process engine); the run [`spec`] every
//! agent reads; the [`launcher`] that spawns, watches and signals agent processes (the
//! [`process_link::Supervisor`]) and its resource [`limits`]. The errors, signal flags, build
//! identity and latency profile every process keeps are `base`'s; agents on other hosts (the
//! Zenoh bridge, ROS 2) are the `remote` crate's, on top of this one.
//!
//! Limits: no math and no outputs. `world` is the truth and `agents` the mind; neither knows
//! about processes. What a run writes (summary, CSV, run.bin) is the `outputs` and `recording` crates'.

pub mod agent_loop;
pub mod agent_output;
pub mod agent_process;
pub mod launcher;
pub mod limits;
pub mod logging;
pub mod ownership;
pub mod process_link;
pub mod programs;
pub mod realtime;
pub mod replay;
pub mod run_namespace;
pub mod schedule;
pub mod shm_guard;
pub mod spec;
