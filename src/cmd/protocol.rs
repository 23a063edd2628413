//! `swarm protocol --emit c|python`: the wire layout generated from `ipc/src/msg.rs`.

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::{Emit, ProtocolArgs};

pub fn run(a: &ProtocolArgs) -> Result<ExitCode> {
    print!(
        "{}",
        match a.emit {
            Emit::C => ipc::layout::c_header(),
            Emit::Python => ipc::layout::python_layout(),
        }
    );
    Ok(ExitCode::SUCCESS)
}
