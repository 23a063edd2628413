//! `swarm protocol --emit c|python|controller`: the wire layout generated from `ipc/src/msg.rs`,
//! and the controller ABI from `ipc/src/controller.rs`.

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::{Emit, ProtocolArgs};

pub fn run(a: &ProtocolArgs) -> Result<ExitCode> {
    print!(
        "{}",
        match a.emit {
            Emit::C => ipc::layout::c_header(),
            Emit::Python => ipc::layout::python_layout(),
            Emit::Controller => ipc::controller::c_header(),
        }
    );
    Ok(ExitCode::SUCCESS)
}
