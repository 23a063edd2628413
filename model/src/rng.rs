//! Seeded, portable random streams.
//!
//! Every consumer of randomness gets its own ChaCha8 stream of the run's seed, so a draw never
//! depends on the order in which MRVs are stepped, on how many threads step them, or on which
//! process steps them: that is what makes an in-process run and a multi-process run of the same
//! seed write the same bytes. ChaCha8 is specified bit for bit and does not depend on the
//! platform.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The generator used throughout.
pub type SimRng = ChaCha8Rng;

/// A named stream of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Random initial positions and headings.
    InitialStates,
    /// Perturbations of the initial estimates.
    InitialEstimates,
    /// The choice of agents for `--kill random:K@T`.
    FaultPlan,
    /// Odometry noise of MRV `i`.
    Odometry(u32),
    /// Fix noise (compass, position, range) of MRV `i`.
    Fix(u32),
    /// Neighbour range/bearing noise and beacon loss as sensed by MRV `i`.
    Neighbours(u32),
    /// The Lévy legs of MRV `i`'s search (drawn by its agent).
    Search(u32),
    /// The jitter of MRV `i`'s sensing delay (`sensing.delay_jitter_ticks`).
    SensingJitter(u32),
    /// The loss of the messages delivered to MRV `i` (`comms.loss`).
    MessageLoss(u32),
    /// The bytes of byzantine MRV `i`'s `garbage` messages.
    MessageLies(u32),
    /// The failures of one kind (0 crashes, 1 hangs, 2 byzantine agents) drawn from
    /// `faults.crash_fraction`, `hang_fraction` and `byzantine_count`.
    Failures(u32),
}

impl Stream {
    fn id(self) -> u64 {
        match self {
            Stream::InitialStates => 0,
            Stream::InitialEstimates => 1,
            Stream::FaultPlan => 2,
            Stream::Odometry(i) => 16 + 4 * u64::from(i),
            Stream::Fix(i) => 17 + 4 * u64::from(i),
            Stream::Neighbours(i) => 18 + 4 * u64::from(i),
            Stream::Search(i) => 19 + 4 * u64::from(i),
            // Above every per-MRV stream of the four above (ids < 2^34).
            Stream::SensingJitter(i) => (1 << 40) + u64::from(i),
            Stream::MessageLoss(i) => (2 << 40) + u64::from(i),
            Stream::MessageLies(i) => (3 << 40) + u64::from(i),
            Stream::Failures(k) => 3 + u64::from(k.min(12)),
        }
    }
}

/// The generator of `stream` under `seed`.
pub fn stream_rng(seed: u64, stream: Stream) -> SimRng {
    let mut rng = SimRng::seed_from_u64(seed);
    rng.set_stream(stream.id());
    rng
}

/// One draw of `N(0, σ²)`. Each noise source has its own stream, so a source that is switched
/// off (and skips its draws) does not shift the others.
#[inline]
pub fn gaussian(rng: &mut SimRng, sigma: f64) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    z * sigma
}

/// One draw of `U[0, 1)`.
#[inline]
pub fn uniform(rng: &mut SimRng) -> f64 {
    use rand::RngExt;
    rng.random::<f64>()
}

/// Fills `out` with uniform random bytes.
#[inline]
pub fn fill_bytes(rng: &mut SimRng, out: &mut [u8]) {
    use rand::Rng;
    rng.fill_bytes(out);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f64> = (0..4).map(|_| gaussian(&mut stream_rng(7, Stream::Odometry(3)), 1.0)).collect();
        let mut r = stream_rng(7, Stream::Odometry(3));
        let first = gaussian(&mut r, 1.0);
        assert_eq!(a[0], first);
        let mut other = stream_rng(7, Stream::Odometry(4));
        assert_ne!(first, gaussian(&mut other, 1.0));
        let mut seed = stream_rng(8, Stream::Odometry(3));
        assert_ne!(first, gaussian(&mut seed, 1.0));
    }

    #[test]
    fn known_value_pins_the_generator() {
        // Bits drawn with rand 0.10 / rand_chacha 0.10 / rand_distr 0.6. If this fails, every
        // recorded output of every seed changes: bump recording::FORMAT_VERSION and the golden
        // files, and say so in the change log.
        use rand::Rng;
        let got = [
            uniform(&mut stream_rng(1, Stream::InitialStates)).to_bits(),
            gaussian(&mut stream_rng(7, Stream::Odometry(3)), 1.0).to_bits(),
            stream_rng(42, Stream::Fix(0)).next_u64(),
            stream_rng(0, Stream::Neighbours(9)).next_u64(),
        ];
        let want: [u64; 4] = [
            0x3fd9_c253_3aa3_2902, // U[0, 1) ≈ 0.4025
            0x3ff3_1982_ccce_e44f, // N(0, 1) ≈ 1.1937
            0x8c9f_cc38_b3dc_0e9a,
            0x16dd_3d82_d2e2_5487,
        ];
        assert_eq!(got, want, "{got:#018x?}");
    }
}
