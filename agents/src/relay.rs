//! Relay cooperation (`control.cooperation = "relay"`, beyond the report): the report's beacon
//! carried over several hops with messages. Each MRV sends a one-byte hop count: 0 when it sees
//! the target, otherwise one more than the least it hears. A blind MRV follows the neighbours
//! of the least hop count it hears exactly as Fig. 9 follows beaconing MRVs, so the gradient
//! toward the target reaches MRVs that no seeing MRV is in range of.
//!
//! A heard beacon counts as hop 0: relay knows everything the beacon tells, and with every
//! message lost it moves as the report's beacon does.

use ipc::{Inbox, MAX_NEIGHBOURS, NeighbourObs};

/// The largest hop count sent: a count that would pass it is sent as it (254 hops is no swarm's).
pub const MAX_HOPS: u8 = 254;

/// The hop count neighbour `k` announces: 0 if its beacon is heard, else the first byte of its
/// message, if one came.
#[inline]
fn hops_of(n: &NeighbourObs, inbox: Option<&Inbox>, k: usize) -> Option<u8> {
    if n.beacon != 0 {
        return Some(0);
    }
    let m = inbox?.messages().get(k)?;
    (m.from == n.id).then(|| m.payload().first().copied()).flatten()
}

/// What a blind MRV running relay hears: the least hop count among its neighbours, if any.
pub fn least_hops(neighbours: &[NeighbourObs], inbox: Option<&Inbox>) -> Option<u8> {
    neighbours.iter().enumerate().filter_map(|(k, n)| hops_of(n, inbox, k)).min()
}

/// The hop count an MRV sends: 0 when it sees the target; one more than the least it hears
/// (at most [`MAX_HOPS`]); nothing when it hears none.
pub fn hop_count(sees_target: bool, least_heard: Option<u8>) -> Option<u8> {
    if sees_target { Some(0) } else { least_heard.map(|h| h.saturating_add(1).min(MAX_HOPS)) }
}

/// The neighbours as Fig. 9 is to see them under relay: the "beacon" of each is whether it
/// announced the least hop count `least`, so that the report's follow law (sum or nearest)
/// draws the MRV toward them. Returns how many entries of `out` are valid.
pub fn leaders_view(
    neighbours: &[NeighbourObs],
    inbox: Option<&Inbox>,
    least: u8,
    out: &mut [NeighbourObs; MAX_NEIGHBOURS],
) -> usize {
    let n = neighbours.len().min(MAX_NEIGHBOURS);
    for (k, (o, nb)) in out.iter_mut().zip(&neighbours[..n]).enumerate() {
        *o = *nb;
        o.beacon = (hops_of(nb, inbox, k) == Some(least)) as u8;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc::Message;

    fn inbox_with(hops: &[Option<u8>]) -> (Vec<NeighbourObs>, Inbox) {
        let mut inbox = Inbox::default();
        let mut ns = Vec::new();
        for (k, h) in hops.iter().enumerate() {
            ns.push(NeighbourObs::at(10.0 + k as f64, 0.0, k as u32 + 10, false));
            let mut m = Message { from: k as u32 + 10, ..Message::default() };
            if let Some(h) = h {
                (m.len, m.bytes[0]) = (1, *h);
            }
            inbox.messages[k] = m;
        }
        inbox.n_messages = hops.len() as u32;
        (ns, inbox)
    }

    #[test]
    fn the_least_heard_hop_count_leads_and_is_passed_on_plus_one() {
        let (ns, inbox) = inbox_with(&[Some(3), None, Some(1), Some(1)]);
        assert_eq!(least_hops(&ns, Some(&inbox)), Some(1));
        assert_eq!(hop_count(false, Some(1)), Some(2));
        assert_eq!(hop_count(true, Some(1)), Some(0), "a seeing MRV is hop 0 whatever it hears");
        assert_eq!(hop_count(false, None), None, "nothing heard, nothing sent");
        assert_eq!(hop_count(false, Some(254)), Some(254));
        let mut view = [NeighbourObs::default(); MAX_NEIGHBOURS];
        let n = leaders_view(&ns, Some(&inbox), 1, &mut view);
        assert_eq!(view[..n].iter().map(|o| o.beacon).collect::<Vec<_>>(), vec![0, 0, 1, 1]);
    }

    #[test]
    fn a_heard_beacon_is_hop_zero_and_a_message_from_another_id_is_not_read() {
        let (mut ns, mut inbox) = inbox_with(&[Some(2), Some(5)]);
        ns[1].beacon = 1;
        assert_eq!(least_hops(&ns, Some(&inbox)), Some(0));
        assert_eq!(least_hops(&ns, None), Some(0), "without messages the beacon alone");
        ns[1].beacon = 0;
        inbox.messages[0].from = 99;
        assert_eq!(least_hops(&ns, Some(&inbox)), Some(5), "entry 0 is not neighbour 0's");
    }
}
