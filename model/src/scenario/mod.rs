//! Scenario types: every parameter of a run, as read from a TOML file, overridden with
//! `--set key=value`, and validated into a [`Scenario`].
//!
//! Flow: [`parse`] reads the text (errors carry line and column), fills defaults, applies each
//! override to the full table (unknown keys and type mismatches are refused by name), then
//! [`Scenario::validate`] refuses non-physical values. [`Scenario::variant`] resolves one of the
//! scenario's named variants (e.g. with and without cooperation) the same way.

mod error;
mod overrides;
mod schema;
mod validate;

pub use error::ScenarioError;
pub use overrides::{Override, apply_overrides, from_toml, parse, parse_set_flag, to_toml};
pub use schema::*;
