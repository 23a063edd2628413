//! Integration tests: one binary, modules by topic. Tests that start processes use their own
//! iceoryx2 namespace (`util::RunGuard`) and clean up after themselves.

mod util;

#[cfg(feature = "zenoh")]
mod bridge;
mod cli;
mod controllers;
mod docs;
mod estimator;
mod examples;
mod faults;
#[cfg(feature = "foxglove")]
mod foxglove;
mod gsf;
mod hostile;
mod mc;
mod messages;
mod misbehaving;
mod parallel;
mod protocol;
mod python;
mod realtime;
mod replay;
#[cfg(feature = "ros2")]
mod ros2;
mod run;
mod safety;
mod search;
mod signals;
mod slurm;
mod swarm;
mod telemetry;
mod view;
mod warm;
