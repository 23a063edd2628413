//! The bridge's frames on Zenoh: a [`FrameHeader`] (magic, kind, run token, build, tick, item
//! count) followed by `count` plain-old-data items (`SensorSample`s down, `Command`s up).

use bytemuck::{Pod, Zeroable};

const MAGIC: u32 = 0x4d52_5642; // "MRVB"

/// What a frame holds.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// Agent side → world side: "I am here" (build in the header).
    Join = 1,
    /// World side → agent side: the run spec bytes.
    Spec = 2,
    /// World side → agent side: one tick's sensor samples of the remote agents.
    Down = 3,
    /// Agent side → world side: their commands and hellos.
    Up = 4,
    /// World side → agent side: a fresh bridge asks for the latest answers again.
    Sync = 5,
    /// World side → agent side: alive, nothing to say.
    Beat = 6,
    /// Agent side → world side: every agent here has its Stop.
    Bye = 7,
}

/// Header of every frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct FrameHeader {
    pub magic: u32,
    pub kind: u32,
    pub run_token: u64,
    pub build_id: u64,
    pub tick: u64,
    pub count: u32,
    pub _pad: u32,
}

impl FrameHeader {
    pub fn is(&self, kind: FrameKind) -> bool {
        self.kind == kind as u32
    }
}

/// A frame of `kind` carrying `items`.
pub fn encode<T: Pod>(kind: FrameKind, run_token: u64, build_id: u64, tick: u64, items: &[T]) -> Vec<u8> {
    let h =
        FrameHeader { magic: MAGIC, kind: kind as u32, run_token, build_id, tick, count: items.len() as u32, _pad: 0 };
    let mut out = Vec::with_capacity(std::mem::size_of::<FrameHeader>() + std::mem::size_of_val(items));
    out.extend_from_slice(bytemuck::bytes_of(&h));
    out.extend_from_slice(bytemuck::cast_slice(items));
    out
}

/// Splits a frame into its header and payload; `None` for a foreign frame.
pub fn decode(bytes: &[u8]) -> Option<(FrameHeader, &[u8])> {
    let n = std::mem::size_of::<FrameHeader>();
    if bytes.len() < n {
        return None;
    }
    let h: FrameHeader = bytemuck::pod_read_unaligned(&bytes[..n]);
    (h.magic == MAGIC).then_some((h, &bytes[n..]))
}

/// The items of a payload of `T`s (copied: the payload is not aligned).
pub fn items<T: Pod>(payload: &[u8], count: u32) -> Option<Vec<T>> {
    let size = std::mem::size_of::<T>();
    if payload.len() != size * count as usize {
        return None;
    }
    Some(payload.chunks_exact(size).map(bytemuck::pod_read_unaligned).collect())
}

/// Frames refused from foreign peers, reported once per kind of mismatch.
#[derive(Default)]
pub struct Refusals {
    build: bool,
    token: bool,
}

impl Refusals {
    /// Whether `h` belongs to this run (`token`) and build; says once why it does not.
    pub fn check(&mut self, side: &str, h: &FrameHeader, token: u64, build: u64) -> bool {
        if h.build_id != build {
            if !std::mem::replace(&mut self.build, true) {
                tracing::warn!(
                    "swarm {side}: refusing frames of build {:016x} (this run is build {build:016x})",
                    h.build_id
                );
            }
            return false;
        }
        if h.run_token != token {
            if !std::mem::replace(&mut self.token, true) {
                tracing::warn!(
                    "swarm {side}: refusing frames of run token {:016x} (this run's token is {token:016x})",
                    h.run_token
                );
            }
            return false;
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc::{Command, SensorSample};

    #[test]
    fn a_frame_decodes_to_what_was_encoded() {
        let mut s = SensorSample { recipient: 7, ..SensorSample::default() };
        s.header.tick = 42;
        let bytes = encode(FrameKind::Down, 1, 2, 42, &[s, s]);
        let (h, payload) = decode(&bytes).expect("own frame");
        assert!(h.is(FrameKind::Down));
        assert_eq!((h.run_token, h.build_id, h.tick, h.count), (1, 2, 42, 2));
        let back: Vec<SensorSample> = items(payload, h.count).expect("items");
        assert_eq!(back, vec![s, s]);
        // A payload that does not hold `count` items of the type is refused, not misread.
        assert!(items::<Command>(payload, h.count).is_none());
        assert!(items::<SensorSample>(&payload[1..], h.count).is_none());
    }

    #[test]
    fn foreign_and_short_frames_are_refused() {
        assert!(decode(b"short").is_none());
        let mut bytes = encode::<u8>(FrameKind::Beat, 0, 0, 0, &[]);
        bytes[0] ^= 0xff;
        assert!(decode(&bytes).is_none());
    }
}
