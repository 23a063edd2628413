//! What a command asks of Foxglove (`--foxglove`, `--pace`, `output.mcap`), whatever this build
//! holds: `output.mcap` needs the `mcap` feature (default), `--foxglove` the `foxglove` feature;
//! without one, asking is an error that says how to get it.

use std::path::Path;

use anyhow::Result;

use model::Scenario;

use crate::LiveOptions;
use base::errors::bad_input;
use outputs::writer::RunWriter;

#[cfg(not(feature = "foxglove"))]
const MISSING: &str = "this swarm was built without the `foxglove` feature (the live server); rebuild with \
                       `cargo build --release --features foxglove`";
#[cfg(not(feature = "mcap"))]
const MISSING_MCAP: &str = "this swarm was built without the `mcap` feature (it is in the default build); \
                            rebuild with `cargo build --release`";

/// The command's Foxglove outputs: its live server, if any.
#[derive(Clone, Default)]
pub struct FoxgloveRequest {
    #[cfg(feature = "foxglove")]
    live: Option<std::sync::Arc<crate::foxglove::LiveServer>>,
}

impl std::fmt::Debug for FoxgloveRequest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FoxgloveRequest").field("live", &self.live_address()).finish()
    }
}

impl FoxgloveRequest {
    /// Checks the flags and the runs' `output.mcap` before anything is written, and starts the
    /// live server for `--foxglove`.
    pub fn start(out: &LiveOptions, runs: &[&Scenario]) -> Result<Self> {
        if let Some(p) = out.pace
            && !(p >= 0.0 && p.is_finite())
        {
            return Err(bad_input(format!("--pace {p}: expected simulated seconds per wall second ≥ 0 (0: unpaced)")));
        }
        if out.pace.is_some() && out.foxglove.is_none() {
            return Err(bad_input("--pace paces a run only while Foxglove watches it; it needs --foxglove"));
        }
        if let Some(w) = out.foxglove_wait {
            if !(w >= 0.0 && w.is_finite()) {
                return Err(bad_input(format!("--foxglove-wait {w}: expected seconds ≥ 0")));
            }
            if out.foxglove.is_none() {
                return Err(bad_input("--foxglove-wait waits for a Foxglove client; it needs --foxglove"));
            }
        }
        #[cfg(not(feature = "mcap"))]
        if runs.iter().any(|s| s.output.mcap) {
            return Err(bad_input(format!("output.mcap = true: {MISSING_MCAP}")));
        }
        let _ = runs;
        #[cfg(feature = "foxglove")]
        {
            let live = match &out.foxglove {
                Some(addr) => Some(crate::foxglove::LiveServer::start(
                    addr,
                    out.pace.unwrap_or(crate::foxglove::DEFAULT_PACE),
                    out.foxglove_wait.map(model::text::duration_s),
                )?),
                None => None,
            };
            Ok(Self { live })
        }
        #[cfg(not(feature = "foxglove"))]
        {
            if let Some(a) = &out.foxglove {
                return Err(bad_input(format!("--foxglove {a}: {MISSING}")));
            }
            Ok(Self::default())
        }
    }

    /// A live server at `address` with the default pace and no wait (`swarm bench`).
    #[cfg(feature = "foxglove")]
    pub fn serve(address: &str) -> Result<Self> {
        Ok(Self { live: Some(crate::foxglove::LiveServer::start(address, crate::foxglove::DEFAULT_PACE, None)?) })
    }

    /// What the live server has cost so far: seconds in the runs' frame calls, and CPU
    /// seconds of its own threads (`swarm bench`).
    #[cfg(feature = "foxglove")]
    pub fn live_cost(&self) -> (f64, f64) {
        self.live.as_ref().map_or((0.0, 0.0), |l| (l.busy_seconds(), l.thread_cpu_seconds()))
    }

    /// `HOST:PORT` of the live server.
    pub fn live_address(&self) -> Option<String> {
        #[cfg(feature = "foxglove")]
        {
            self.live.as_ref().map(|l| l.address().to_string())
        }
        #[cfg(not(feature = "foxglove"))]
        {
            None
        }
    }

    /// Sends `writer`'s frames to the live server and, with `output.mcap`, to `dir/run.mcap`.
    /// `paced`: the run may be slowed to `--pace` while watched (not a real-time run).
    pub fn attach(&self, writer: &mut RunWriter, dir: &Path, s: &Scenario, paced: bool) -> Result<()> {
        #[cfg(feature = "mcap")]
        {
            #[cfg(feature = "foxglove")]
            let live = self.live.clone();
            #[cfg(not(feature = "foxglove"))]
            let live: Option<std::sync::Arc<crate::foxglove::LiveServer>> = None;
            if live.is_none() && !s.output.mcap {
                return Ok(());
            }
            let mcap = s.output.mcap.then(|| dir.join("run.mcap"));
            let out = crate::foxglove::FoxgloveOut::new(
                writer.header(),
                writer.declarations(),
                s,
                mcap.as_deref(),
                live,
                paced,
            )?;
            writer.observe(Box::new(out));
            Ok(())
        }
        #[cfg(not(feature = "mcap"))]
        {
            let _ = (writer, dir, paced);
            if s.output.mcap {
                return Err(bad_input(format!("output.mcap = true: {MISSING_MCAP}")));
            }
            Ok(())
        }
    }
}
