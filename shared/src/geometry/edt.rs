//! Exact Euclidean distance transform of a land mask in linear time (Felzenszwalb–Huttenlocher).
//!
//! Given a row-major boolean grid where `true` marks land (an obstacle), the
//! transform gives every cell its Euclidean distance to the nearest land cell,
//! with the same meaning as MATLAB's `bwdist` applied to the land mask.
//!
//! The algorithm is separable: the exact 1-D squared distance transform
//! (the lower envelope of parabolas of Felzenszwalb & Huttenlocher, "Distance
//! Transforms of Sampled Functions", 2012) is applied down every column and
//! then along every row. Down a column the sampled function is 0 on land and
//! infinite elsewhere, whose lower envelope is simply the squared distance to
//! the nearest land cell of that column; it is computed with two sweeps that
//! walk whole rows, so memory is read contiguously. Along each row the
//! general envelope construction is used. Each pass is linear, so the whole
//! transform costs `O(rows * cols)`. Scratch buffers are allocated once per
//! call.
//!
//! Squared distances are integers well inside the range where `f64` is exact,
//! and the parabola intersections are compared exactly (as fractions), so the
//! result equals a brute-force transform bit for bit.

/// Squared Euclidean distance (in cells) from every cell to the nearest land cell.
///
/// `land` is row-major (`land[r * cols + c]`), `true` = land. The result has
/// the same layout and length: `0.0` on land cells, the squared distance in
/// cells to the nearest land cell elsewhere (always a whole number).
///
/// Sentinels:
/// - If the map contains no land at all, every cell is `f64::INFINITY`.
/// - If `rows == 0`, `cols == 0`, `rows * cols` overflows, or
///   `land.len() != rows * cols`, the input is rejected and an empty `Vec` is
///   returned. This function never panics.
#[must_use]
pub fn squared_edt(land: &[bool], rows: usize, cols: usize) -> Vec<f64> {
    transform(land, rows, cols, |squared| squared)
}

/// Euclidean distance in metres from every cell to the nearest land cell.
///
/// Equals `sqrt(squared_edt(..)) * resolution`, where `resolution` is the
/// side of one cell in metres (expected positive and finite). Land cells are
/// `0.0`. If the map has no land at all every cell is `f64::INFINITY`
/// (whatever the resolution). Invalid dimensions give an empty `Vec`, exactly
/// as for [`squared_edt`].
#[must_use]
pub fn distance_transform(land: &[bool], rows: usize, cols: usize, resolution: f64) -> Vec<f64> {
    transform(land, rows, cols, |squared| squared.sqrt() * resolution)
}

/// The two-pass transform; `finish` maps each finite squared distance to the
/// value stored (it is fused into the last pass to save a sweep over the map).
fn transform(land: &[bool], rows: usize, cols: usize, finish: impl Fn(f64) -> f64) -> Vec<f64> {
    let n = match rows.checked_mul(cols) {
        Some(n) if n > 0 && n == land.len() => n,
        _ => return Vec::new(),
    };
    // Without land every distance is infinite. With land, some column has
    // land, so every row gets at least one finite sample in pass 2 and every
    // output is finite.
    if !land.contains(&true) {
        return vec![f64::INFINITY; n];
    }

    // Pass 1: down every column. The sampled function of a column is 0 on
    // land and infinite elsewhere, so the lower envelope of its parabolas is
    // simply the squared distance to the nearest land cell in that column.
    // It is computed exactly with two sweeps (down, then up) that walk whole
    // rows at a time, which keeps memory access contiguous; `run[c]` is the
    // distance in cells to the last land cell met in column `c` (infinite if
    // none yet). The down sweep stores its distances in `grid`.
    let mut grid: Vec<f64> = Vec::with_capacity(n);
    let mut run = vec![f64::INFINITY; cols];
    for land_row in land.chunks_exact(cols) {
        for (r, &is_land) in run.iter_mut().zip(land_row) {
            let next = *r + 1.0;
            *r = if is_land { 0.0 } else { next };
        }
        grid.extend_from_slice(&run);
    }

    // The up sweep finishes the column pass one row at a time, bottom to
    // top, and hands each finished row straight to pass 2, the general
    // lower-envelope transform along the row, which overwrites that row of
    // `grid` with the final values.
    run.fill(f64::INFINITY);
    let mut scratch = Scratch::new(cols);
    for (row, land_row) in grid
        .chunks_exact_mut(cols)
        .zip(land.chunks_exact(cols))
        .rev()
    {
        for (r, &is_land) in run.iter_mut().zip(land_row) {
            let next = *r + 1.0;
            *r = if is_land { 0.0 } else { next };
        }
        for ((column_sq, &up), &down) in scratch.input.iter_mut().zip(&run).zip(row.iter()) {
            let nearest = down.min(up);
            *column_sq = nearest * nearest;
        }
        scratch.envelope(row, &finish);
    }

    grid
}

/// One parabola of the lower envelope: vertex at `pos` with height `height`
/// (`lift = height + pos^2`), lowest from the bound `num / den` (`den > 0`)
/// up to the bound of the next slot. Bounds are kept as fractions so that
/// building the envelope needs no division and every comparison is exact.
///
/// The field order is deliberate: with `num` and `den` apart, the compiler
/// cannot fuse their loads into one 16-byte load, which would miss
/// store-to-load forwarding from the two 8-byte stores that wrote them.
#[derive(Clone, Copy)]
#[repr(C)]
struct Slot {
    num: f64,
    pos: f64,
    den: f64,
    lift: f64,
    height: f64,
}

/// Buffers for the 1-D transform along a row, allocated once per call.
struct Scratch {
    /// Sampled function to transform (`INFINITY` = no parabola here).
    input: Vec<f64>,
    /// The lower envelope; slot 0 starts at minus infinity (a sentinel, so
    /// the pop loop needs no range check).
    slots: Vec<Slot>,
    /// Per sample, the last envelope slot that starts there (0 if none);
    /// one extra entry collects slots that start past the row.
    marks: Vec<usize>,
    /// Positions and values of the samples that pass the prefilter.
    cand_pos: Vec<f64>,
    cand_val: Vec<f64>,
}

impl Scratch {
    fn new(len: usize) -> Self {
        let empty = Slot {
            pos: 0.0,
            height: 0.0,
            lift: 0.0,
            num: f64::NEG_INFINITY,
            den: 1.0,
        };
        Self {
            input: vec![0.0; len],
            slots: vec![empty; len],
            marks: vec![0; len + 1],
            cand_pos: vec![0.0; len],
            cand_val: vec![0.0; len],
        }
    }

    /// Exact 1-D squared distance transform of `input[..n]` into `out`
    /// (`n = out.len()`): `out[q] = finish(min_p (q - p)^2 + input[p])`.
    ///
    /// Infinite samples contribute no parabola (they could never be the
    /// minimum), so no `inf - inf` intersection is ever formed and no NaN can
    /// arise. The caller guarantees at least one finite sample; if there is
    /// none the row is filled with infinity anyway. `out` must not be longer
    /// than the scratch (it is sized for the row); if it were, nothing is
    /// written.
    ///
    /// Parabolas `p < q` intersect at `s = num / den` with
    /// `num = (f[q] + q^2) - (f[p] + p^2)` and `den = 2 (q - p) > 0`. All
    /// of these are integers, and the cross-multiplied comparisons below (and
    /// the floor of the quotient in the read-off) stay exact in `f64` while
    /// `(rows^2 + cols^2) * 2 * cols < 2^53`, i.e. for any map up to about
    /// 10^5 cells on a side.
    fn envelope(&mut self, out: &mut [f64], finish: &impl Fn(f64) -> f64) {
        let n = out.len();
        if n == 0 || self.input.len() < n || self.marks.len() <= n {
            // Unreachable: the scratch is sized for the row length.
            return;
        }
        let m = self.candidates(n);
        if m == 0 {
            out.fill(f64::INFINITY);
            return;
        }
        let k = self.lower_envelope(m);
        self.read_off(k, out, finish);
    }

    /// Candidate parabolas of `input[..n]` into `cand_*`, compacted without branches;
    /// returns how many. Parabola q can only be the lowest somewhere if it dips below
    /// both neighbours q - 1 and q + 1 somewhere; since it differs from each of them by a
    /// linear function, that is exactly 2 f[q] < 2 + f[q-1] + f[q+1] (integers, so
    /// exact). Every parabola that is the strict minimum somewhere passes, so the
    /// envelope is unchanged; on cluttered maps this drops many parabolas before the
    /// branchy stack work. Infinite samples never pass (`inf < x` is false), an infinite
    /// neighbour never rejects, and the end samples have one neighbour only, which cannot
    /// dominate them.
    #[inline(always)]
    fn candidates(&mut self, n: usize) -> usize {
        let f = &self.input[..n];
        let cand_pos = &mut self.cand_pos[..n];
        let cand_val = &mut self.cand_val[..n];
        let mut m = 0usize;
        cand_pos[0] = 0.0;
        cand_val[0] = f[0];
        m += usize::from(f[0] < f64::INFINITY);
        if n > 2 {
            let mut qf = 1.0f64;
            for ((&left, &fq), &right) in f[..n - 2].iter().zip(&f[1..n - 1]).zip(&f[2..]) {
                cand_pos[m] = qf;
                cand_val[m] = fq;
                m += usize::from(2.0 * fq < 2.0 + left + right);
                qf += 1.0;
            }
        }
        if n > 1 {
            cand_pos[m] = (n - 1) as f64;
            cand_val[m] = f[n - 1];
            m += usize::from(f[n - 1] < f64::INFINITY);
        }
        m
    }

    /// The lower envelope of the `m` candidates into `slots[..=k]`; returns k. The top of
    /// the stack is kept in `top` (registers) as well as in `slots[k]`: reading a
    /// just-written slot straight back from memory would stall on store-to-load
    /// forwarding, and the top is read on every step.
    #[inline(always)]
    fn lower_envelope(&mut self, m: usize) -> usize {
        let (cand_pos, cand_val, slots) = (&self.cand_pos, &self.cand_val, &mut self.slots);
        let here = cand_pos[0];
        let mut top = Slot {
            pos: here,
            height: cand_val[0],
            lift: cand_val[0] + here * here,
            num: f64::NEG_INFINITY,
            den: 1.0,
        };
        slots[0] = top;
        let mut k = 0usize;
        for (&qf, &fq) in cand_pos[1..m].iter().zip(&cand_val[1..m]) {
            let lift = fq + qf * qf;
            loop {
                let num = lift - top.lift;
                let den = 2.0 * (qf - top.pos);
                // Pop the top while the new parabola undercuts it at or before its
                // start: num / den <= top.num / top.den. The slot-0 bound is minus
                // infinity, so this stops there.
                if num * top.den <= top.num * den {
                    k -= 1;
                    top = slots[k];
                } else {
                    k += 1;
                    top = Slot {
                        pos: qf,
                        height: fq,
                        lift,
                        num,
                        den,
                    };
                    slots[k] = top;
                    break;
                }
            }
        }
        k
    }

    /// Read the envelope `slots[..=k]` off into `out`. Slot j is the lowest for the
    /// samples q with bound[j] < q <= bound[j + 1], so it starts at floor(bound[j]) + 1,
    /// and since the bounds increase strictly the slot in charge of q is the largest j
    /// whose start is <= q. Mark each slot at its start (later slots overwrite earlier
    /// ones with the same start, which is right: those earlier ones own no sample) and
    /// take a running maximum: no data-dependent branch, and no serial dependency but the
    /// maximum itself. The float-to-int cast truncates (= floor for the non-negative
    /// bounds that need it) and saturates, and the `min` sends starts past the row to the
    /// spare last mark.
    #[inline(always)]
    fn read_off(&mut self, k: usize, out: &mut [f64], finish: &impl Fn(f64) -> f64) {
        let n = out.len();
        let (slots, marks) = (&self.slots, &mut self.marks[..=n]);
        marks.fill(0);
        for (j, slot) in (1..).zip(slots.get(1..=k).unwrap_or_default()) {
            let bound = slot.num / slot.den;
            let start = if bound < 0.0 {
                0
            } else {
                (bound as usize).saturating_add(1).min(n)
            };
            marks[start] = j;
        }
        let mut owner = 0usize;
        let mut qf = 0.0f64;
        for (value, &mark) in out.iter_mut().zip(marks.iter()) {
            owner = owner.max(mark);
            let slot = slots[owner];
            let dq = qf - slot.pos;
            *value = finish(dq * dq + slot.height);
            qf += 1.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// O(N^2) reference: squared distance to the nearest land cell.
    fn brute_force(land: &[bool], rows: usize, cols: usize) -> Vec<f64> {
        let lands: Vec<(i64, i64)> = (0..rows * cols)
            .filter(|&i| land[i])
            .map(|i| ((i / cols) as i64, (i % cols) as i64))
            .collect();
        (0..rows * cols)
            .map(|i| {
                let (r, c) = ((i / cols) as i64, (i % cols) as i64);
                lands
                    .iter()
                    .map(|&(lr, lc)| ((r - lr).pow(2) + (c - lc).pow(2)) as f64)
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    #[test]
    fn matches_brute_force_on_random_maps_of_random_sizes_and_densities() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x05ee_ded7);
        let densities = [0.0, 0.001, 0.02, 0.1, 0.3, 0.5, 0.8, 0.97, 1.0];
        for trial in 0..600 {
            let rows = rng.gen_range(1..=40);
            let cols = rng.gen_range(1..=40);
            let density = densities[trial % densities.len()];
            let land: Vec<bool> = (0..rows * cols).map(|_| rng.gen_bool(density)).collect();
            let fast = squared_edt(&land, rows, cols);
            let slow = brute_force(&land, rows, cols);
            assert_eq!(fast, slow, "trial {trial}: {rows}x{cols} density {density}");
        }
    }

    #[test]
    fn matches_brute_force_on_sparse_maps_with_far_apart_land() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        for trial in 0..200 {
            let rows = rng.gen_range(1..=40);
            let cols = rng.gen_range(1..=40);
            let mut land = vec![false; rows * cols];
            for _ in 0..rng.gen_range(1..=3) {
                let i = rng.gen_range(0..rows * cols);
                land[i] = true;
            }
            assert_eq!(
                squared_edt(&land, rows, cols),
                brute_force(&land, rows, cols),
                "trial {trial}: {rows}x{cols}"
            );
        }
    }

    #[test]
    fn matches_brute_force_on_larger_sparse_and_long_thin_maps() {
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        for &(rows, cols, density) in &[
            (150, 110, 0.002),
            (97, 203, 0.004),
            (1, 500, 0.01),
            (500, 1, 0.01),
            (2, 300, 0.005),
            (300, 3, 0.005),
        ] {
            let mut land: Vec<bool> = (0..rows * cols).map(|_| rng.gen_bool(density)).collect();
            land[rng.gen_range(0..rows * cols)] = true;
            assert_eq!(
                squared_edt(&land, rows, cols),
                brute_force(&land, rows, cols),
                "{rows}x{cols} density {density}"
            );
        }
    }

    #[test]
    fn very_long_rows_and_columns_stay_exact() {
        let cols = 100_000;
        let mut row = vec![false; cols];
        for &c in &[0, 31_337, 31_338, 99_999] {
            row[c] = true;
        }
        assert_eq!(squared_edt(&row, 1, cols), brute_force(&row, 1, cols));

        let (rows, cols) = (40_000, 2);
        let mut column = vec![false; rows * cols];
        column[2 * 17_001] = true; // row 17001, column 0
        column[2 * 39_000 + 1] = true; // row 39000, column 1
        let sq = squared_edt(&column, rows, cols);
        assert_eq!(sq, brute_force(&column, rows, cols));
        assert_eq!(sq[0], 17_001f64 * 17_001.0);
        assert_eq!(sq[1], 17_001f64 * 17_001.0 + 1.0);
    }

    #[test]
    fn columns_without_land_take_their_distance_from_other_columns() {
        // Land only in column 0 (rows 0 and 2): other columns have no land.
        let land = [
            true, false, false, false, //
            false, false, false, false, //
            true, false, false, false, //
        ];
        let sq = squared_edt(&land, 3, 4);
        assert_eq!(
            sq,
            vec![
                0.0, 1.0, 4.0, 9.0, //
                1.0, 2.0, 5.0, 10.0, //
                0.0, 1.0, 4.0, 9.0,
            ]
        );
        assert!(sq.iter().all(|d| d.is_finite()));
    }

    #[test]
    fn map_without_land_is_infinite_everywhere() {
        let land = vec![false; 6 * 9];
        assert!(squared_edt(&land, 6, 9).iter().all(|d| *d == f64::INFINITY));
        let metres = distance_transform(&land, 6, 9, 2.5);
        assert_eq!(metres.len(), 54);
        assert!(metres.iter().all(|d| *d == f64::INFINITY));
    }

    #[test]
    fn all_land_map_is_zero_everywhere() {
        let land = vec![true; 4 * 11];
        assert!(squared_edt(&land, 4, 11).iter().all(|d| *d == 0.0));
        assert!(distance_transform(&land, 4, 11, 3.0)
            .iter()
            .all(|d| *d == 0.0));
    }

    #[test]
    fn one_pixel_land_map_is_zero() {
        assert_eq!(squared_edt(&[true], 1, 1), vec![0.0]);
        assert_eq!(distance_transform(&[true], 1, 1, 5.0), vec![0.0]);
    }

    #[test]
    fn one_pixel_water_map_is_infinite() {
        assert_eq!(squared_edt(&[false], 1, 1), vec![f64::INFINITY]);
        assert_eq!(distance_transform(&[false], 1, 1, 5.0), vec![f64::INFINITY]);
    }

    #[test]
    fn single_land_pixel_in_middle_of_7x5_map_gives_known_distances() {
        let (rows, cols) = (7, 5);
        let mut land = vec![false; rows * cols];
        land[3 * cols + 2] = true; // centre of the map
        let sq = squared_edt(&land, rows, cols);
        let at = |r: usize, c: usize| sq[r * cols + c];
        assert_eq!(at(3, 2), 0.0);
        assert_eq!(at(3, 3), 1.0);
        assert_eq!(at(2, 2), 1.0);
        assert_eq!(at(2, 3), 2.0);
        assert_eq!(at(3, 0), 4.0);
        assert_eq!(at(0, 2), 9.0);
        assert_eq!(at(0, 0), 13.0);
        assert_eq!(at(6, 4), 13.0);
        assert_eq!(at(5, 1), 5.0);

        let metres = distance_transform(&land, rows, cols, 0.5);
        assert_eq!(metres[3 * cols + 2], 0.0);
        assert_eq!(metres[3 * cols + 4], 1.0);
        assert_eq!(metres[0], 13f64.sqrt() * 0.5);
        assert_eq!(metres[2 * cols + 3], 2f64.sqrt() * 0.5);
    }

    #[test]
    fn one_row_map_gives_distance_along_the_row() {
        let land = [false, false, true, false, false, false, false, true, false];
        let sq = squared_edt(&land, 1, land.len());
        assert_eq!(sq, vec![4.0, 1.0, 0.0, 1.0, 4.0, 4.0, 1.0, 0.0, 1.0]);
        let metres = distance_transform(&land, 1, land.len(), 10.0);
        assert_eq!(metres[0], 20.0);
        assert_eq!(metres[4], 20.0);
    }

    #[test]
    fn one_column_map_gives_distance_down_the_column() {
        let land = [true, false, false, false, false, true];
        let sq = squared_edt(&land, land.len(), 1);
        assert_eq!(sq, vec![0.0, 1.0, 4.0, 4.0, 1.0, 0.0]);
        let water = [false; 5];
        assert!(squared_edt(&water, 5, 1).iter().all(|d| d.is_infinite()));
    }

    #[test]
    fn mismatched_length_or_zero_dimension_returns_empty() {
        assert!(squared_edt(&[true, false, true], 2, 2).is_empty());
        assert!(squared_edt(&[true; 5], 2, 2).is_empty());
        assert!(squared_edt(&[], 0, 3).is_empty());
        assert!(squared_edt(&[], 3, 0).is_empty());
        assert!(squared_edt(&[], 0, 0).is_empty());
        assert!(squared_edt(&[true], usize::MAX, 2).is_empty());
        assert!(distance_transform(&[true, false, true], 2, 2, 1.0).is_empty());
        assert!(distance_transform(&[], 0, 0, 1.0).is_empty());
    }

    #[test]
    fn distance_transform_is_root_of_squared_times_resolution() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (rows, cols) = (23, 31);
        let land: Vec<bool> = (0..rows * cols).map(|_| rng.gen_bool(0.05)).collect();
        let sq = squared_edt(&land, rows, cols);
        let metres = distance_transform(&land, rows, cols, 0.25);
        for (m, s) in metres.iter().zip(&sq) {
            assert_eq!(*m, s.sqrt() * 0.25);
        }
    }
}
