//! What the link remembers while it watches who holds each MRV's ports: the next agents of the
//! sweep (every agent once per [`SWEEP_TICKS`] ticks, a window of them per tick), and the
//! holders already said, so that each is said once.

use std::collections::BTreeSet;

use world::scheduler::Port;

/// Ticks over which every agent's ports are looked at once ([`super::ProcessLink::check_ports`]).
pub const SWEEP_TICKS: u32 = 16;

#[derive(Debug, Default)]
pub(crate) struct PortWatch {
    /// `(victim, pid, port)` already said.
    said: BTreeSet<(u32, u32, u8)>,
    /// The next agent the sweep looks at.
    next: u32,
    /// The pids of a port's holders, reused from look to look.
    pub(crate) pids: Vec<u32>,
}

impl PortWatch {
    /// How many agents of `n` one tick's window looks at.
    pub(crate) fn window(n: u32) -> u32 {
        n.div_ceil(SWEEP_TICKS)
    }

    /// The next agent of the sweep over `n` agents.
    pub(crate) fn next(&mut self, n: u32) -> u32 {
        let n = n.max(1);
        let id = self.next % n;
        self.next = (id + 1) % n;
        id
    }

    /// True the first time process `pid` is found holding `victim`'s `port`: it is to be said.
    pub(crate) fn first_sight(&mut self, victim: u32, pid: u32, port: Port) -> bool {
        self.said.insert((victim, pid, port as u8))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sweep_looks_at_every_agent_once_per_sweep_ticks() {
        let mut w = PortWatch::default();
        for n in [1u32, 5, 16, 40, 1024] {
            let mut seen = vec![0u32; n as usize];
            for _ in 0..SWEEP_TICKS {
                for _ in 0..PortWatch::window(n) {
                    seen[w.next(n) as usize] += 1;
                }
            }
            assert!(seen.iter().all(|&c| c >= 1), "n = {n}: {seen:?}");
        }
        assert_eq!(PortWatch::window(40), 3);
    }

    #[test]
    fn a_holder_is_said_once_per_victim_and_port() {
        let mut w = PortWatch::default();
        assert!(w.first_sight(6, 4711, Port::Commands));
        assert!(!w.first_sight(6, 4711, Port::Commands));
        assert!(w.first_sight(6, 4711, Port::Sensors), "another port");
        assert!(w.first_sight(7, 4711, Port::Commands), "another victim");
    }
}
