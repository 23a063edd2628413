//! Messages between neighbours (`comms`): what each MRV has on the air, how it reaches the
//! neighbours that sense it, and what is lost on the way. The world carries payloads and never
//! reads them; a byzantine MRV's message lie is played here, whatever program runs the liar.
//!
//! None of it exists (no buffer, no stream, no draw) when `comms.message_bytes` is 0, so a run
//! without messages is the run it was before messages existed.

use std::collections::VecDeque;

use ipc::{Command, Inbox, Kind, MAX_MESSAGE_BYTES, Message, SensorSample, WORLD_ID};
use model::Pose;
use model::rng::{SimRng, Stream, fill_bytes, stream_rng, uniform};
use model::scenario::{BeaconLie, Scenario};

/// One MRV's payload on the air (`len` 0: none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Payload {
    len: u32,
    sent_tick: u64,
    bytes: [u8; MAX_MESSAGE_BYTES],
}

impl Payload {
    const NONE: Payload = Payload { len: 0, sent_tick: 0, bytes: [0; MAX_MESSAGE_BYTES] };

    fn of(c: &Command) -> Self {
        let mut p = Payload { len: c.message().len() as u32, sent_tick: c.header.tick, bytes: [0; MAX_MESSAGE_BYTES] };
        p.bytes[..p.len as usize].copy_from_slice(c.message());
        p
    }
}

/// Messages sent, delivered and lost, per MRV (`summary.json`'s `messages`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MessageCounts {
    /// Messages this MRV put on the air (one per applied command that carried one).
    pub sent: u64,
    /// Deliveries of this MRV's messages to its neighbours (one per neighbour and tick).
    pub delivered: u64,
    /// Deliveries of this MRV's messages lost to `comms.loss` (a neighbour in range whose entry
    /// came without it).
    pub lost: u64,
    /// Messages delivered to this MRV.
    pub received: u64,
}

/// The messages of a run.
#[derive(Debug, Clone)]
pub struct Comms {
    range: f64,
    loss: f64,
    delay: usize,
    /// Per MRV: the payload its neighbours receive at the next sensing.
    on_air: Vec<Payload>,
    /// Per MRV, under `comms.delay_ticks`: payloads sent and not yet on the air, oldest first.
    in_flight: Vec<VecDeque<Payload>>,
    /// Per receiving MRV, under `comms.loss`.
    loss_rngs: Vec<SimRng>,
    /// Per MRV: its message lie, and the stream of a `garbage` liar's bytes.
    lies: Vec<Option<(BeaconLie, SimRng)>>,
    /// The inboxes of the current tick, index = MRV id (entries of inactive MRVs are stale).
    inboxes: Vec<Inbox>,
    counts: Vec<MessageCounts>,
}

impl Comms {
    /// `None` when messages are off.
    pub fn new(s: &Scenario, lies: &[Option<BeaconLie>]) -> Option<Self> {
        let n = lies.len();
        s.messages_on().then(|| Self {
            range: s.comms_range(),
            loss: s.comms.loss,
            delay: s.comms.delay_ticks as usize,
            on_air: vec![Payload::NONE; n],
            in_flight: if s.comms.delay_ticks > 0 { vec![VecDeque::new(); n] } else { Vec::new() },
            loss_rngs: if s.comms.loss > 0.0 {
                (0..n as u32).map(|i| stream_rng(s.seed, Stream::MessageLoss(i))).collect()
            } else {
                Vec::new()
            },
            lies: lies
                .iter()
                .enumerate()
                .map(|(i, l)| {
                    l.filter(|l| l.in_messages()).map(|l| (l, stream_rng(s.seed, Stream::MessageLies(i as u32))))
                })
                .collect(),
            inboxes: vec![Inbox::default(); n],
            counts: vec![MessageCounts::default(); n],
        })
    }

    pub fn inboxes(&self) -> &[Inbox] {
        &self.inboxes
    }

    pub fn counts(&self) -> &[MessageCounts] {
        &self.counts
    }

    /// What byzantine MRV `i` transmits in place of its agent's message `c`: as many random bytes
    /// (`garbage`), or a message delivered to it this tick, the first of its inbox in the order of
    /// its neighbour list (`replay`; nothing when none came). An honest MRV's message goes out as
    /// sent.
    pub fn play_lie(&mut self, i: usize, c: &mut Command) {
        let Some((lie, rng)) = &mut self.lies[i] else { return };
        if c.message_len == 0 {
            return;
        }
        match lie {
            BeaconLie::Garbage => {
                let n = c.message().len();
                fill_bytes(rng, &mut c.message[..n]);
            }
            BeaconLie::Replay => match self.inboxes[i].messages().iter().find(|m| m.len > 0) {
                Some(m) => c.set_message(m.payload()),
                None => c.set_message(&[]),
            },
            BeaconLie::AlwaysOn | BeaconLie::BlindOn => {}
        }
    }

    /// MRV `i`'s command `c` was applied: its message goes on the air (after `comms.delay_ticks`).
    pub fn transmit(&mut self, i: usize, c: &Command) {
        let p = Payload::of(c);
        if p.len > 0 {
            self.counts[i].sent += 1;
        }
        if self.delay == 0 {
            self.on_air[i] = p;
            return;
        }
        let ring = &mut self.in_flight[i];
        ring.push_back(p);
        self.on_air[i] = if ring.len() > self.delay { ring.pop_front().expect("not empty") } else { Payload::NONE };
    }

    /// MRV `i` is frozen or parked: nothing of it is on the air, and what was in flight is gone.
    pub fn silence(&mut self, i: usize) {
        self.on_air[i] = Payload::NONE;
        if let Some(ring) = self.in_flight.get_mut(i) {
            ring.clear();
        }
    }

    /// Writes active MRV `i`'s inbox for its freshly sensed sample `s`: the message on the air of
    /// each neighbour in its list closer than `comms.range` (true distance), unless lost.
    pub fn deliver(&mut self, i: usize, s: &SensorSample, poses: &[Pose]) {
        let inbox = &mut self.inboxes[i];
        inbox.header = ipc::Header { tick: s.header.tick, sender: WORLD_ID, kind: Kind::Sensors as u32, ..s.header };
        let p = poses[i];
        let mut delivered = 0;
        let neighbours = s.neighbours();
        for (m, n) in inbox.messages.iter_mut().zip(neighbours) {
            let j = n.id as usize;
            let air = &self.on_air[j];
            *m = Message { from: n.id, ..Message::default() };
            if air.len == 0 {
                continue;
            }
            let (dx, dy) = (poses[j].x - p.x, poses[j].y - p.y);
            if dx * dx + dy * dy >= self.range * self.range {
                continue;
            }
            if self.loss > 0.0 && uniform(&mut self.loss_rngs[i]) < self.loss {
                self.counts[j].lost += 1;
                continue;
            }
            (m.len, m.sent_tick, m.bytes) = (air.len, air.sent_tick, air.bytes);
            delivered += 1;
        }
        inbox.n_messages = neighbours.len() as u32;
        inbox.delivered = delivered;
    }

    /// Counts what active MRV `i`'s inbox (after any sensing delay) finally holds.
    pub fn count_delivered(&mut self, i: usize) {
        let Self { inboxes, counts, .. } = self;
        let inbox = &inboxes[i];
        counts[i].received += u64::from(inbox.delivered);
        for m in inbox.messages().iter().filter(|m| m.len > 0) {
            counts[m.from as usize].delivered += 1;
        }
    }

    /// Inbox `i`, for the sensing delay to file and replace.
    pub fn inbox_mut(&mut self, i: usize) -> &mut Inbox {
        &mut self.inboxes[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::World;
    use model::InitialConditions;
    use model::scenario::MrvSpec;

    /// Three MRVs on a line, 30 m apart: 0 and 2 are 60 m apart.
    fn three(set: impl Fn(&mut Scenario)) -> (World, Scenario) {
        let mut s = Scenario::default();
        s.swarm.count = 0;
        s.swarm.mrvs =
            (0..3).map(|k| MrvSpec { x: 200.0 + 30.0 * k as f64, y: 0.0, theta: 0.0, parked: false }).collect();
        s.comms.message_bytes = 4;
        set(&mut s);
        let ic = InitialConditions::generate(&s);
        (World::new(&s, &ic), s)
    }

    fn say(w: &mut World, payloads: [&[u8]; 3]) -> Vec<SensorSample> {
        let mut out = vec![SensorSample::default(); 3];
        w.sense(&mut out);
        let k = w.tick();
        let mut cmds = vec![Command::default(); 3];
        for (i, c) in cmds.iter_mut().enumerate() {
            c.header.tick = k;
            c.set_message(payloads[i]);
            w.relay(i, c);
        }
        w.apply(&cmds);
        out
    }

    fn heard(w: &World, i: usize) -> Vec<(u32, Vec<u8>)> {
        w.inboxes()[i].messages().iter().filter(|m| m.len > 0).map(|m| (m.from, m.payload().to_vec())).collect()
    }

    #[test]
    fn a_message_reaches_the_neighbours_in_range_at_the_next_sensing_on_their_entries() {
        let (mut w, _) = three(|_| {});
        say(&mut w, [b"a", b"bb", b""]);
        let s = say(&mut w, [b"", b"", b""]);
        assert_eq!(heard(&w, 0), vec![(1, b"bb".to_vec())], "MRV 2 sent nothing");
        let mut two = heard(&w, 2);
        two.sort();
        assert_eq!(two, vec![(0, b"a".to_vec()), (1, b"bb".to_vec())], "MRV 0 is 60 m away, within 75");
        assert_eq!(heard(&w, 1), vec![(0, b"a".to_vec())]);
        // Entry k is neighbour k of the sample.
        for (i, sample) in s.iter().enumerate().take(3) {
            let ids: Vec<u32> = sample.neighbours().iter().map(|n| n.id).collect();
            let froms: Vec<u32> = w.inboxes()[i].messages().iter().map(|m| m.from).collect();
            assert_eq!(ids, froms, "MRV {i}");
        }
        let c = w.message_counts();
        assert_eq!((c[0].sent, c[1].sent, c[2].sent), (1, 1, 0));
        assert_eq!((c[1].delivered, c[0].delivered, c[1].received, c[2].received), (2, 2, 1, 2));
        // The next tick nothing was sent: nothing is heard.
        say(&mut w, [b"", b"", b""]);
        assert!(heard(&w, 0).is_empty());
    }

    #[test]
    fn range_delay_loss_and_frozen_senders_are_the_worlds() {
        let (mut w, _) = three(|s| s.comms.range = Some(40.0));
        say(&mut w, [b"a", b"", b"c"]);
        say(&mut w, [b"", b"", b""]);
        assert_eq!(heard(&w, 2), Vec::new(), "60 m is beyond comms.range 40");
        assert_eq!(heard(&w, 1).len(), 2);

        let (mut w, _) = three(|s| s.comms.delay_ticks = 2);
        say(&mut w, [b"x", b"", b""]);
        say(&mut w, [b"", b"", b""]);
        say(&mut w, [b"", b"", b""]);
        assert!(heard(&w, 1).is_empty(), "two ticks late: not yet");
        say(&mut w, [b"", b"", b""]);
        let m = w.inboxes()[1].messages().iter().find(|m| m.len > 0).copied().expect("arrived");
        assert_eq!((m.from, m.sent_tick, m.payload()), (0, 0, &b"x"[..]));

        let (mut w, _) = three(|s| s.comms.loss = 1.0);
        say(&mut w, [b"a", b"b", b"c"]);
        say(&mut w, [b"", b"", b""]);
        assert!((0..3).all(|i| heard(&w, i).is_empty()));
        assert_eq!(w.message_counts().iter().map(|c| c.lost).sum::<u64>(), 6, "every pair is in range, both ways");

        let (mut w, _) = three(|_| {});
        w.freeze(0);
        say(&mut w, [b"a", b"", b""]);
        say(&mut w, [b"", b"", b""]);
        assert!(heard(&w, 1).is_empty(), "a frozen MRV sends nothing");
    }

    #[test]
    fn liars_send_garbage_of_the_same_length_or_replay_what_they_heard() {
        let liar_at = |k: usize, lie| {
            let (_, s) = three(|s| s.faults.byzantine_count = 0);
            let mut ic = InitialConditions::generate(&s);
            ic.mrvs[k].lie = Some(lie);
            World::new(&s, &ic)
        };
        let liar = |lie| liar_at(1, lie);
        let mut w = liar(BeaconLie::Garbage);
        say(&mut w, [b"", b"hops", b""]);
        say(&mut w, [b"", b"", b""]);
        let got = heard(&w, 0);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].1.len(), 4, "as long as what its agent sent");
        assert_ne!(got[0].1, b"hops".to_vec());

        let mut w = liar(BeaconLie::Replay);
        say(&mut w, [b"", b"mine", b"zz"]);
        assert!(w.message_counts()[1].sent == 0, "nothing heard yet: nothing to replay");
        say(&mut w, [b"", b"mine", b""]);
        say(&mut w, [b"", b"", b""]);
        assert_eq!(heard(&w, 0), vec![(1, b"zz".to_vec())], "it replays MRV 2's message as its own");
        // Of two senders it replays the first of its inbox, whatever it says.
        let mut w = liar_at(0, BeaconLie::Replay);
        say(&mut w, [b"", b"one", b"two"]);
        say(&mut w, [b"mine", b"", b""]);
        let first = heard(&w, 0)[0].1.clone();
        say(&mut w, [b"", b"", b""]);
        assert_eq!(heard(&w, 1), vec![(0, first)]);
    }
}
