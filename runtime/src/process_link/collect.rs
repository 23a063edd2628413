//! Real time's collection: the world looks at the answers on its own clock until the tick's
//! end ([`ProcessLink::collect_until`], driven by `crate::realtime`).

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use ipc::Command;
use world::scheduler::{Failure, LinkError};

use super::{ProcessLink, STALL, Turn};

/// The longest the world sleeps between looks at the answers, the stop flag and the clock
/// (with `nanosleep`, whose timer has microsecond resolution).
const RT_SLICE: Duration = Duration::from_millis(5);

impl ProcessLink<'_> {
    /// Real time found `id` silent past the deadline: its next answer revives it.
    pub fn mark_silent(&mut self, id: u32) {
        self.agents[id as usize].turn = Turn::Silent;
    }

    /// Real time: collects until `until`, keeping each agent's newest valid command in `held`
    /// (zero-order hold); `fresh[i]` says whether `i` answered `tick` itself.
    ///
    /// The world never blocks on an event here: iceoryx2's event timeout is `SO_RCVTIMEO`, which
    /// the kernel counts in whole scheduler ticks (4 ms at 250 Hz), so a wait meant to end
    /// before a tick boundary overslept it. Instead it sleeps with `nanosleep` (high-resolution)
    /// in slices of at most [`RT_SLICE`] and drains the answers after each slice; the agents do
    /// not wake the world at all in real time (their samples carry `NO_WAKE`).
    pub fn collect_until(
        &mut self,
        tick: u64,
        to: &[u32],
        until: Instant,
        held: &mut [Command],
        fresh: &mut [bool],
        failures: &mut Vec<Failure>,
    ) -> Result<(), LinkError> {
        // Agents that poll are not woken; one that blocked is found by the stall timer.
        let polling = self.cfg.wake.polls();
        let slice = if polling { STALL } else { RT_SLICE };
        loop {
            // Hellos of late joiners and refused duplicates still signal; never blocks.
            self.wait_once(Duration::ZERO, tick, held)?;
            let mut pending = false;
            for &id in to {
                if self.agents[id as usize].waiting() {
                    self.drain(id, tick, held)?;
                }
                if self.agents[id as usize].waiting() {
                    pending = true;
                } else {
                    fresh[id as usize] = true;
                }
            }
            if pending && polling {
                self.unstall()?;
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() || self.stop.load(Ordering::Relaxed) {
                break;
            }
            std::thread::sleep(left.min(slice));
        }
        self.check_deaths(failures);
        self.take_drops(failures);
        for &id in to {
            let i = id as usize;
            // Any valid command that arrived (this tick's or a late one) is a sign of life.
            if std::mem::take(&mut self.agents[i].arrived) {
                fresh[i] = true;
            }
            if self.agents[i].waiting() {
                self.agents[i].turn = Turn::Idle;
                self.agents[i].stats.missed += 1;
            }
        }
        Ok(())
    }
}
