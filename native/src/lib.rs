//! Controllers in C and C++ (`mrv-agent --controller LIB.so`), the way ARGoS loads its
//! controllers: a shared library per controller, each MRV still its own process.
//!
//! Role: load a library and check it ([`library`]), make its controller from the run's spec
//! ([`spec`]), and call it once per tick on the sample in place, holding a reply the world
//! would drop as the Python kit holds it ([`agent`]). The ABI itself (structs and function
//! names) is [`ipc::controller`], and its header `ipc/include/mrv_controller.h`.
//!
//! Limits: no transport and no math. What the library does inside a call is its own: a crash
//! is the MRV's process's death and a call that never returns is its silence, which the world
//! detects as for any agent.

pub mod agent;
pub mod library;
pub mod spec;

pub use agent::NativeAgent;
pub use library::{Library, LoadError};
pub use spec::SpecInput;
