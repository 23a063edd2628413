//! Range gating of neighbours with a uniform spatial grid: O(N) work per tick for a swarm of
//! bounded density, allocation-free after the first tick.
//!
//! Every MRV is binned into square cells of side `cell` (at least the query radius), the bins are
//! sorted by cell key, and a query scans the 3×3 cells around the MRV.

use model::Pose;

/// The spatial grid of one tick's true positions.
#[derive(Debug, Clone, Default)]
pub struct RangeGate {
    cell: f64,
    /// `(cell key, MRV id)` sorted by key.
    entries: Vec<(u64, u32)>,
    /// The MRVs' ids and positions in the order of `entries`: a query reads its cells' runs
    /// contiguously instead of gathering poses from all over the swarm.
    ids: Vec<u32>,
    xs: Vec<f64>,
    ys: Vec<f64>,
    /// Open-addressing table of the occupied cells: `(key, start, end)` into `entries` (and `ids`, `xs`, `ys`), `end`
    /// 0 for an empty slot. Rebuilt each tick; a lookup is O(1) (binary searches of the sorted
    /// entries were the world tick's largest cost after the neighbour sensor).
    table: Vec<(u64, u32, u32)>,
    shift: u32,
}

#[inline]
fn slot_of(key: u64, shift: u32) -> usize {
    (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> shift) as usize
}

/// Cell coordinates are clamped so that the key packing cannot overflow however far an MRV
/// wanders; beyond ±2³⁰ cells MRVs simply share edge cells (still correct, only slower).
const CELL_LIMIT: f64 = (1u64 << 30) as f64;

#[inline]
fn cell_coord(v: f64, cell: f64) -> i64 {
    let c = (v / cell).floor();
    let c = if c.is_nan() { 0.0 } else { c.clamp(-CELL_LIMIT, CELL_LIMIT) };
    c as i64
}

#[inline]
fn key(cx: i64, cy: i64) -> u64 {
    (((cx + (1 << 31)) as u64) << 32) | ((cy + (1 << 31)) as u64)
}

impl RangeGate {
    /// A grid whose cells are `cell` wide; queries must not reach further than `cell`.
    pub fn new(cell: f64) -> Self {
        Self {
            cell,
            entries: Vec::new(),
            ids: Vec::new(),
            xs: Vec::new(),
            ys: Vec::new(),
            table: Vec::new(),
            shift: 61,
        }
    }

    /// Bins the positions of this tick.
    pub fn rebuild(&mut self, poses: &[Pose]) {
        self.entries.clear();
        self.entries.extend(
            poses
                .iter()
                .enumerate()
                .map(|(i, p)| (key(cell_coord(p.x, self.cell), cell_coord(p.y, self.cell)), i as u32)),
        );
        // Positions change little between ticks, so the sort mostly sees sorted runs.
        self.entries.sort_unstable();
        self.ids.clear();
        self.xs.clear();
        self.ys.clear();
        for &(_, j) in &self.entries {
            let p = &poses[j as usize];
            self.ids.push(j);
            self.xs.push(p.x);
            self.ys.push(p.y);
        }
        let cells = self.entries.chunk_by(|a, b| a.0 == b.0).count().max(1);
        let size = (2 * cells).next_power_of_two().max(8);
        self.shift = 64 - size.trailing_zeros();
        self.table.clear();
        self.table.resize(size, (0, 0, 0));
        let mut start = 0usize;
        for run in self.entries.chunk_by(|a, b| a.0 == b.0) {
            let key = run[0].0;
            let mut s = slot_of(key, self.shift);
            while self.table[s].2 != 0 {
                s = (s + 1) & (size - 1);
            }
            self.table[s] = (key, start as u32, (start + run.len()) as u32);
            start += run.len();
        }
    }

    /// The range of cell `key`'s MRVs in `ids`, `xs`, `ys` (empty if the cell is).
    #[inline]
    fn cell_run(&self, key: u64) -> Option<(usize, usize)> {
        let mask = self.table.len() - 1;
        let mut s = slot_of(key, self.shift);
        loop {
            let (k, a, b) = self.table[s];
            if b == 0 {
                return None;
            }
            if k == key {
                return Some((a as usize, b as usize));
            }
            s = (s + 1) & mask;
        }
    }

    /// The MRVs of the three cells `(cx, cy − 1 ..= cy + 1)`: one contiguous range, since the
    /// keys of a column's cells are consecutive integers and the entries are sorted by key.
    #[inline]
    fn column_run(&self, cx: i64, cy: i64) -> std::ops::Range<usize> {
        let (below, here, above) =
            (self.cell_run(key(cx, cy - 1)), self.cell_run(key(cx, cy)), self.cell_run(key(cx, cy + 1)));
        let start = below.or(here).or(above).map_or(0, |r| r.0);
        let end = above.or(here).or(below).map_or(0, |r| r.1);
        start..end
    }

    /// Calls `f(j, dx, dy, d)` for every other MRV `j` within `radius` of MRV `i` (`radius` at
    /// most the cell side), with `(dx, dy)` from `i` to `j` and `d` their distance, in cell
    /// order.
    ///
    /// Each of the three columns of the 3×3 cells is one run of the sorted positions; a run is
    /// filtered in blocks, without a branch per MRV (most of the 3×3 block is out of range: the
    /// circle covers π/9 of it, so an "in range" branch is a coin a predictor cannot learn), and
    /// only the ones in range are handed to `f`.
    #[inline]
    pub fn for_each_within(&self, poses: &[Pose], i: usize, radius: f64, mut f: impl FnMut(u32, f64, f64, f64)) {
        debug_assert!(radius <= self.cell * (1.0 + 1e-12));
        const BLOCK: usize = 64;
        let p = &poses[i];
        let (cx, cy) = (cell_coord(p.x, self.cell), cell_coord(p.y, self.cell));
        let r2 = radius * radius;
        let mut hits = [0u8; BLOCK];
        for dx in -1..=1 {
            let run = self.column_run(cx + dx, cy);
            let (ids, xs, ys) = (&self.ids[run.clone()], &self.xs[run.clone()], &self.ys[run]);
            for ((ids, xs), ys) in ids.chunks(BLOCK).zip(xs.chunks(BLOCK)).zip(ys.chunks(BLOCK)) {
                let mut n = 0;
                for (k, (&x, &y)) in xs.iter().zip(ys).enumerate() {
                    let (ox, oy) = (x - p.x, y - p.y);
                    hits[n] = k as u8;
                    n += usize::from(ox * ox + oy * oy < r2);
                }
                for &k in &hits[..n] {
                    let k = usize::from(k);
                    let j = ids[k];
                    if j as usize != i {
                        let (ox, oy) = (xs[k] - p.x, ys[k] - p.y);
                        f(j, ox, oy, (ox * ox + oy * oy).sqrt());
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn grid_finds_exactly_the_brute_force_neighbours(
            pts in prop::collection::vec((-300.0f64..300.0, -300.0f64..300.0), 1..120), radius in 1.0f64..80.0,
        ) {
            let poses: Vec<Pose> = pts.iter().map(|(x, y)| Pose::new(*x, *y, 0.0)).collect();
            let mut g = RangeGate::new(radius);
            g.rebuild(&poses);
            for i in 0..poses.len() {
                let mut got = Vec::new();
                g.for_each_within(&poses, i, radius, |j, _, _, _| got.push(j));
                got.sort_unstable();
                let want: Vec<u32> = (0..poses.len())
                    .filter(|&j| j != i && (poses[j].xy() - poses[i].xy()).norm_squared() < radius * radius)
                    .map(|j| j as u32)
                    .collect();
                prop_assert_eq!(got, want);
            }
        }
    }

    #[test]
    fn far_and_negative_coordinates_are_binned() {
        let poses = vec![Pose::new(-1e12, 5.0, 0.0), Pose::new(-1e12 + 1.0, 5.0, 0.0), Pose::new(1e12, -1e12, 0.0)];
        let mut g = RangeGate::new(10.0);
        g.rebuild(&poses);
        let mut n = 0;
        g.for_each_within(&poses, 0, 10.0, |_, _, _, _| n += 1);
        assert_eq!(n, 1);
    }
}
