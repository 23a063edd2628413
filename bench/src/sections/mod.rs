//! The sections of `swarm bench`, one file each, in the order they run (see `super::ALL`).

pub mod bridge;
pub mod ceiling;
pub mod controllers;
pub mod engine;
#[cfg(feature = "foxglove")]
mod foxglove;
pub mod latency;
pub mod loaded;
pub mod lockstep;
pub mod messages;
pub mod python;
pub mod realtime;
#[cfg(feature = "ros2")]
mod ros2;
pub mod roundtrip;
pub mod startup;
pub mod study;
pub mod telemetry;

use anyhow::Result;

use super::{Bench, Section};

/// What a live Foxglove server and `output.mcap` cost a run (`foxglove.rs`, feature `foxglove`).
pub struct Foxglove;

impl Section for Foxglove {
    fn name(&self) -> &'static str {
        "foxglove"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        #[cfg(feature = "foxglove")]
        return foxglove::section(&mut b.out, b.quick, b.work);
        #[cfg(not(feature = "foxglove"))]
        {
            use std::fmt::Write as _;
            let _ = writeln!(b.out, "Foxglove rows skipped: this swarm was built without the `foxglove` feature.\n");
            Ok(())
        }
    }
}

/// What `--ros2` costs a run with a subscriber to every topic (`ros2.rs`, feature `ros2`).
pub struct Ros2;

impl Section for Ros2 {
    fn name(&self) -> &'static str {
        "ros2"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        #[cfg(feature = "ros2")]
        return ros2::section(&mut b.out, b.quick, b.work);
        #[cfg(not(feature = "ros2"))]
        {
            use std::fmt::Write as _;
            let _ = writeln!(b.out, "ROS 2 rows skipped: this swarm was built without the `ros2` feature.\n");
            Ok(())
        }
    }
}
