//! What every process of the product keeps, whichever crate it runs: bad input and
//! interruption as typed errors ([`errors`]: exit status 2 and 130), the one stop flag of
//! SIGINT and SIGTERM ([`signals`]), the build's identity ([`build_info`]: a world and an agent of
//! different builds refuse each other), and the latency [`profile`] read from the stamps every
//! message carries.
//!
//! Role: the floor under the transport (`runtime`) and under what a run writes (`outputs`,
//! `live`), so that writing a file never needs the transport.

pub mod build_info;
pub mod errors;
pub mod profile;
pub mod signals;
