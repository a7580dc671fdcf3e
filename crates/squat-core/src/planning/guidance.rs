//! Global guidance: A* on a coarse 3-D occupancy grid of the *known* (inflated) obstacles
//! over the flight bounds. The MPC is local and can stall in front of a dead end; the
//! guidance path gives it an intermediate goal around it. A search that finds no path is
//! the planner's evidence that the goal cannot be reached through what it knows.
//!
//! A cell is blocked when its centre lies inside a known inflated obstacle. The search
//! starts from the free cells the start can see: a straight segment from the start to the
//! cell's centre that stays out of every marked obstacle. (The nearest free cell alone can
//! lie on the far side of a gap the vehicle cannot pass: wedged in its mouth, the vehicle
//! would be handed a path through it and stall there for good.)

use std::cell::RefCell;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::Vector3;

use crate::world::Obstacle;

/// How many shells of cells around the start [`GuidanceGrid::search`] looks through for a
/// free cell the start sees (4 m with the default 0.5 m cells, within the sensing range).
pub const VISIBLE_SHELLS: i64 = 8;

/// Occupancy grid over the flight bounds.
#[derive(Clone, Debug)]
pub struct GuidanceGrid {
    /// Centre of cell (0, 0, 0), m.
    origin: Vector3<f64>,
    /// Cell size, m.
    cell_m: f64,
    /// Cells per axis.
    dims: [usize; 3],
    /// Blocked flags, x fastest.
    blocked: Vec<bool>,
    /// The obstacles marked so far with the clearance a straight segment from the start
    /// must keep from each (the exact Minkowski sum, not the conservative inflated shape).
    marked: Vec<(Obstacle, f64)>,
    /// Extra clearance a start's line of sight keeps beyond each marked clearance (the
    /// tube and the constraint margin the plans keep), m.
    sight_margin_m: f64,
    /// Whether a diagonal step may pass a blocked cell ([`GuidanceGrid::cuts_a_corner`]):
    /// only on a grid marked by [`GuidanceGrid::mark_by_clearance`], whose blocked cells
    /// hold no point that keeps the clearance.
    corners_open: bool,
}

thread_local! {
    /// The search's per-cell arrays, kept between searches on this thread: a planner with
    /// the guidance on searches at every replan, and fresh arrays (17 bytes a cell, 3 MB
    /// for the forest's 180 000 cells) cost a page fault per 4 kB. Kept per thread, not
    /// per grid, so copies of a planner (the GUI's snapshots, timing clones) carry none and
    /// find them warm. At most about 25 bytes a cell of the largest grid searched on the
    /// thread ([`crate::limits::GUIDANCE_CELLS`]).
    static SCRATCH: RefCell<SearchScratch> = RefCell::new(SearchScratch::default());
}

/// A* bookkeeping reused between searches. A cell's cost and parent are valid in the
/// current search when its `seen` stamp is the search's epoch, and it is closed when its
/// `closed` stamp is; bumping the epoch clears all three at once.
#[derive(Debug, Default)]
struct SearchScratch {
    epoch: u32,
    seen: Vec<u32>,
    closed: Vec<u32>,
    cost: Vec<f64>,
    parent: Vec<usize>,
    open: Vec<Open>,
}

impl SearchScratch {
    /// Start a search over `n` cells: every cell unseen and open.
    fn begin(&mut self, n: usize) {
        if self.seen.len() != n || self.epoch == u32::MAX {
            self.seen = vec![0; n];
            self.closed = vec![0; n];
            self.cost = vec![f64::INFINITY; n];
            self.parent = vec![usize::MAX; n];
            self.epoch = 0;
        }
        self.epoch += 1;
    }

    fn cost(&self, i: usize) -> f64 {
        if self.seen[i] == self.epoch {
            self.cost[i]
        } else {
            f64::INFINITY
        }
    }

    fn parent(&self, i: usize) -> usize {
        if self.seen[i] == self.epoch {
            self.parent[i]
        } else {
            usize::MAX
        }
    }

    fn set(&mut self, i: usize, cost: f64, parent: usize) {
        self.seen[i] = self.epoch;
        self.cost[i] = cost;
        self.parent[i] = parent;
    }

    fn is_closed(&self, i: usize) -> bool {
        self.closed[i] == self.epoch
    }

    fn close(&mut self, i: usize) {
        self.closed[i] = self.epoch;
    }
}

#[derive(Copy, Clone, Debug, PartialEq)]
struct Open {
    f: f64,
    g: f64,
    idx: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f, ties broken by larger g then index (deterministic).
        other
            .f
            .total_cmp(&self.f)
            .then(self.g.total_cmp(&other.g))
            .then(other.idx.cmp(&self.idx))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl GuidanceGrid {
    /// An empty grid covering `[min, max]` with cubes of `cell_m`.
    pub fn new(min: Vector3<f64>, max: Vector3<f64>, cell_m: f64) -> Self {
        let mut dims = [1usize; 3];
        for i in 0..3 {
            dims[i] = (((max[i] - min[i]) / cell_m).floor() as usize + 1).max(1);
        }
        let span = Vector3::new(
            (dims[0] - 1) as f64 * cell_m,
            (dims[1] - 1) as f64 * cell_m,
            (dims[2] - 1) as f64 * cell_m,
        );
        // Centre the lattice in the bounds.
        let origin = min + ((max - min) - span) / 2.0;
        Self {
            origin,
            cell_m,
            dims,
            blocked: vec![false; dims[0] * dims[1] * dims[2]],
            marked: Vec::new(),
            sight_margin_m: 0.0,
            corners_open: false,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.blocked.len()
    }

    /// Whether the grid has no cells (never: at least one cell per axis).
    pub fn is_empty(&self) -> bool {
        self.blocked.is_empty()
    }

    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    fn coords(&self, idx: usize) -> [usize; 3] {
        let x = idx % self.dims[0];
        let y = (idx / self.dims[0]) % self.dims[1];
        let z = idx / (self.dims[0] * self.dims[1]);
        [x, y, z]
    }

    /// Centre of cell `idx`, m.
    pub fn center(&self, idx: usize) -> Vector3<f64> {
        let c = self.coords(idx);
        self.origin + Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64) * self.cell_m
    }

    fn cell_of(&self, p: &Vector3<f64>) -> [usize; 3] {
        let mut c = [0usize; 3];
        for i in 0..3 {
            let f = ((p[i] - self.origin[i]) / self.cell_m).round();
            c[i] = f.clamp(0.0, (self.dims[i] - 1) as f64) as usize;
        }
        c
    }

    /// Block every cell whose centre lies outside `[min, max]` (the part of the flight
    /// bounds the plans may use).
    pub fn block_outside(&mut self, min: &Vector3<f64>, max: &Vector3<f64>) {
        for idx in 0..self.blocked.len() {
            let c = self.center(idx);
            if (0..3).any(|i| c[i] < min[i] || c[i] > max[i]) {
                self.blocked[idx] = true;
            }
        }
    }

    /// Make a start's line of sight keep `margin_m` more than each marked clearance (what
    /// the plans keep beyond the collision radius: a segment they cannot fly is no way out).
    pub fn set_sight_margin(&mut self, margin_m: f64) {
        self.sight_margin_m = margin_m.max(0.0);
    }

    /// Mark the cells whose centre is inside `inflated` (an already inflated obstacle).
    pub fn mark(&mut self, inflated: &Obstacle) {
        self.marked.push((inflated.clone(), 0.0));
        self.block(inflated);
    }

    /// Mark the cells whose centre is inside `obstacle` inflated by `radius_m`
    /// ([`Obstacle::inflated`], a conservative superset); a start's line of sight keeps
    /// exactly `radius_m` from `obstacle` itself.
    pub fn mark_grown(&mut self, obstacle: &Obstacle, radius_m: f64) {
        self.marked.push((obstacle.clone(), radius_m));
        self.block(&obstacle.inflated(radius_m));
    }

    /// Mark the cells no point of which keeps `keep_m` from `obstacle`: the obstacle is
    /// convex, so its signed distance is a convex function and its largest value over a
    /// cell lies at one of the cell's eight corners; a cell is blocked when every corner
    /// is nearer than `keep_m` (a centre nearer than `keep_m` less half the diagonal
    /// settles it at once). The grid then blocks by true clearance rather than by cell
    /// centre, an optimistic grid: every cell that a way keeping `keep_m` passes through
    /// stays free, and consecutive cells of such a way touch, so with diagonal steps past
    /// blocked cells allowed (this call allows them) a search that finds no path here
    /// proves that no way keeping `keep_m` exists through the marked obstacles. A start's
    /// line of sight keeps `keep_m` plus the sight margin.
    pub fn mark_by_clearance(&mut self, obstacle: &Obstacle, keep_m: f64) {
        self.corners_open = true;
        self.marked.push((obstacle.clone(), keep_m));
        let Some((r0, r1)) = self.cell_range(&obstacle.inflated(keep_m.max(0.0))) else {
            return;
        };
        let half = 0.5 * self.cell_m;
        let sure = keep_m - half * 3f64.sqrt();
        for z in r0[2]..=r1[2] {
            for y in r0[1]..=r1[1] {
                for x in r0[0]..=r1[0] {
                    let idx = self.index([x, y, z]);
                    if self.blocked[idx] {
                        continue;
                    }
                    let c = self.center(idx);
                    if !obstacle.clearance_below(&c, 0.0, keep_m) {
                        continue;
                    }
                    let blocked = obstacle.signed_distance(&c) < sure
                        || (0..8).all(|k| {
                            let corner = c + Vector3::new(
                                if k & 1 == 0 { -half } else { half },
                                if k & 2 == 0 { -half } else { half },
                                if k & 4 == 0 { -half } else { half },
                            );
                            obstacle.signed_distance(&corner) < keep_m
                        });
                    self.blocked[idx] = blocked;
                }
            }
        }
    }

    /// The range of cells (inclusive) that `o`'s bounding box covers, if any.
    fn cell_range(&self, o: &Obstacle) -> Option<([usize; 3], [usize; 3])> {
        let (lo, hi) = o.aabb();
        let mut r0 = [0usize; 3];
        let mut r1 = [0usize; 3];
        for i in 0..3 {
            let a = ((lo[i] - self.origin[i]) / self.cell_m).floor().max(0.0);
            let b = ((hi[i] - self.origin[i]) / self.cell_m)
                .ceil()
                .min((self.dims[i] - 1) as f64);
            if b < 0.0 || a > (self.dims[i] - 1) as f64 {
                return None;
            }
            r0[i] = a as usize;
            r1[i] = b as usize;
        }
        Some((r0, r1))
    }

    fn block(&mut self, inflated: &Obstacle) {
        let Some((r0, r1)) = self.cell_range(inflated) else {
            return;
        };
        for z in r0[2]..=r1[2] {
            for y in r0[1]..=r1[1] {
                for x in r0[0]..=r1[0] {
                    let idx = self.index([x, y, z]);
                    if !self.blocked[idx] && inflated.is_inside(&self.center(idx)) {
                        self.blocked[idx] = true;
                    }
                }
            }
        }
    }

    /// Whether the straight segment `a`–`b` keeps its clearance from every marked obstacle
    /// (the marked clearance plus the sight margin, or what `a` itself has when that is
    /// less), sampled every eighth of a cell, the end points included.
    fn segment_clear(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        self.segment_keeps(a, b, self.sight_margin_m)
    }

    /// Whether the straight segment `a`–`b` keeps each marked clearance plus `extra_m`
    /// (never less than 0) from every marked obstacle, or what `a` itself has when that is
    /// less, sampled every eighth of a cell, the end points included.
    fn segment_keeps(&self, a: &Vector3<f64>, b: &Vector3<f64>, extra_m: f64) -> bool {
        let n = (((b - a).norm() / (self.cell_m / 8.0)).ceil() as usize).max(1);
        let (lo, hi) = (a.inf(b), a.sup(b));
        self.marked.iter().all(|(o, r)| {
            let r = (r + extra_m).max(0.0);
            // Obstacles whose grown box the segment's box does not reach are skipped.
            let (olo, ohi) = o.aabb();
            if (0..3).any(|i| olo[i] - r > hi[i] || ohi[i] + r < lo[i]) {
                return true;
            }
            let need = r.min(o.signed_distance(a) - 1e-9);
            (0..=n).all(|i| {
                let q = a + (b - a) * (i as f64 / n as f64);
                o.box_distance(&q) > need
                    || o.surely_beyond(&q, need)
                    || o.signed_distance(&q) >= need
            })
        })
    }

    /// How far along `path` (from its first point, the start) the start sees without a
    /// break, up to `lookahead_m`, m: the largest arc length `s` such that the straight
    /// segment from the start to every point of the path before `s` (checked every quarter
    /// of a cell) keeps each marked clearance plus the sight margin from its obstacle (or
    /// what the start itself keeps, when that is less): what the plans keep, so that a plan
    /// can fly the segment (keeping the marked clearance alone, formulation 1's grid grown
    /// by the collision radius led a plan keeping 3 cm more into a trunk 0.511 m off the
    /// segment, where it hovered for good: Poisson forest seed 1 at 0.3 trees/m², 10 m
    /// sensing and more). Never less than one cell (or `lookahead_m`, if shorter),
    /// nor than the path's first leg: the first cell is the one the search leaves the start
    /// through, and the path's own steps between cell centres may cut a little off the
    /// corners of what they pass.
    pub fn sight_along(&self, path: &[Vector3<f64>], lookahead_m: f64) -> f64 {
        let length: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let end = lookahead_m.min(length);
        let first = path
            .get(1)
            .map_or(0.0, |q| (q - path[0]).norm())
            .max(self.cell_m)
            .min(end);
        let ds = self.cell_m / 4.0;
        let mut seen = 0.0;
        while seen < end {
            let next = (seen + ds).min(end);
            if !self.segment_clear(&path[0], &point_along(path, next)) {
                break;
            }
            seen = next;
        }
        seen.max(first)
    }

    /// The free cells of the shell at Chebyshev distance `r` cells around cell `c` that lie
    /// inside the grid, z slowest and x fastest.
    fn free_shell(&self, c: [usize; 3], r: i64) -> impl Iterator<Item = usize> + '_ {
        (-r..=r)
            .flat_map(move |dz| (-r..=r).flat_map(move |dy| (-r..=r).map(move |dx| [dx, dy, dz])))
            .filter(move |d| d[0].abs().max(d[1].abs()).max(d[2].abs()) == r)
            .filter_map(move |d| {
                let q = [c[0] as i64 + d[0], c[1] as i64 + d[1], c[2] as i64 + d[2]];
                if (0..3).any(|i| q[i] < 0 || q[i] >= self.dims[i] as i64) {
                    return None;
                }
                let idx = self.index([q[0] as usize, q[1] as usize, q[2] as usize]);
                (!self.blocked[idx]).then_some(idx)
            })
    }

    /// The free cells `p` sees (a clear straight segment to their centre) with their
    /// distance from `p`: those of the nearest shell of cells around `p` that has any, out
    /// to [`VISIBLE_SHELLS`] cells.
    fn visible_free(&self, p: &Vector3<f64>) -> Vec<(usize, f64)> {
        let c = self.cell_of(p);
        let mut out = Vec::new();
        let mut first = None;
        for r in 0..=VISIBLE_SHELLS {
            for idx in self.free_shell(c, r) {
                let centre = self.center(idx);
                if self.segment_clear(p, &centre) {
                    out.push((idx, (centre - p).norm()));
                }
            }
            // One shell beyond the first that has any: a farther cell may be the shorter way.
            if first.is_none() && !out.is_empty() {
                first = Some(r);
            }
            if first.is_some_and(|f| r > f) {
                break;
            }
        }
        out
    }

    /// The free cell nearest to `p` (searching outwards `shells` cells), if any.
    fn nearest_free(&self, p: &Vector3<f64>, shells: i64) -> Option<usize> {
        let c = self.cell_of(p);
        let mut best: Option<(f64, usize)> = None;
        for r in 0..=shells {
            for idx in self.free_shell(c, r) {
                let d = (self.center(idx) - p).norm();
                if best.is_none_or(|(bd, bi)| d < bd || (d == bd && idx < bi)) {
                    best = Some((d, idx));
                }
            }
            if best.is_some() {
                break;
            }
        }
        best.map(|(_, i)| i)
    }

    /// Whether the diagonal step `d` from cell `c` passes a blocked cell: one of the cells
    /// that differ from `c` in only some of the step's axes (the corners of the box the
    /// step crosses). A diagonal step between two blocked cells squeezes through a gap
    /// narrower than the grown obstacles leave (forest-like worlds of thin trunks: the
    /// vehicle was led between two trunks 1.03 m apart, which a plan keeping 0.53 m from
    /// each cannot pass, and hovered in front of them).
    fn cuts_a_corner(&self, c: [usize; 3], d: &[i64; 3]) -> bool {
        if self.corners_open {
            return false;
        }
        // The step's axes, without allocating (this runs for every neighbour searched).
        let mut axes = [0usize; 3];
        let mut n = 0;
        for (i, &di) in d.iter().enumerate() {
            if di != 0 {
                axes[n] = i;
                n += 1;
            }
        }
        if n < 2 {
            return false;
        }
        // Every proper, non-empty subset of the step's axes.
        (1..(1u32 << n) - 1).any(|mask| {
            let mut q = c;
            for (b, &ax) in axes[..n].iter().enumerate() {
                if mask & (1 << b) != 0 {
                    q[ax] = (c[ax] as i64 + d[ax]) as usize;
                }
            }
            self.blocked[self.index(q)]
        })
    }

    /// Shortest 26-connected path of free cell centres from `from` to `to`, starting with
    /// `from` and ending with `to`; `None` when no free path exists. The path leaves
    /// `from` through a free cell it sees (the nearest free cell when it sees none).
    pub fn search(&self, from: &Vector3<f64>, to: &Vector3<f64>) -> Option<Vec<Vector3<f64>>> {
        let mut starts = self.visible_free(from);
        if starts.is_empty() {
            starts.push((self.nearest_free(from, VISIBLE_SHELLS)?, 0.0));
        }
        let g = self.nearest_free(to, 3)?;
        let n = self.len();
        SCRATCH.with_borrow_mut(|sc| self.search_in(sc, from, to, &starts, g, n))
    }

    /// [`GuidanceGrid::search`] from the start cells `starts` to the goal cell `g` in the
    /// scratch arrays `sc`.
    fn search_in(
        &self,
        sc: &mut SearchScratch,
        from: &Vector3<f64>,
        to: &Vector3<f64>,
        starts: &[(usize, f64)],
        g: usize,
        n: usize,
    ) -> Option<Vec<Vector3<f64>>> {
        sc.begin(n);
        let goal_c = self.center(g);
        let h = |i: usize| (self.center(i) - goal_c).norm();
        let mut open = BinaryHeap::from(std::mem::take(&mut sc.open));
        open.clear();
        for &(s, d) in starts {
            sc.set(s, d, usize::MAX);
            open.push(Open {
                f: d + h(s),
                g: d,
                idx: s,
            });
        }
        let mut steps = Vec::with_capacity(26);
        for dz in -1i64..=1 {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    if dx != 0 || dy != 0 || dz != 0 {
                        let len = ((dx * dx + dy * dy + dz * dz) as f64).sqrt() * self.cell_m;
                        steps.push(([dx, dy, dz], len));
                    }
                }
            }
        }
        while let Some(Open { idx, g: gc, .. }) = open.pop() {
            if sc.is_closed(idx) {
                continue;
            }
            sc.close(idx);
            if idx == g {
                break;
            }
            let c = self.coords(idx);
            for (d, len) in &steps {
                let q = [c[0] as i64 + d[0], c[1] as i64 + d[1], c[2] as i64 + d[2]];
                if (0..3).any(|i| q[i] < 0 || q[i] >= self.dims[i] as i64) {
                    continue;
                }
                let j = self.index([q[0] as usize, q[1] as usize, q[2] as usize]);
                if self.blocked[j] || sc.is_closed(j) || self.cuts_a_corner(c, d) {
                    continue;
                }
                let ng = gc + len;
                if ng < sc.cost(j) {
                    sc.set(j, ng, idx);
                    open.push(Open {
                        f: ng + h(j),
                        g: ng,
                        idx: j,
                    });
                }
            }
        }
        sc.open = open.into_vec();
        if !sc.is_closed(g) {
            return None;
        }
        let mut cells = vec![g];
        let mut cur = g;
        while sc.parent(cur) != usize::MAX {
            cur = sc.parent(cur);
            cells.push(cur);
        }
        cells.reverse();
        let mut path = Vec::with_capacity(cells.len() + 2);
        path.push(*from);
        path.extend(cells.iter().map(|&i| self.center(i)));
        path.push(*to);
        Some(path)
    }
}

/// The point at arc length `lookahead_m` along `path` measured from its start (its end if
/// the path is shorter).
pub fn point_along(path: &[Vector3<f64>], lookahead_m: f64) -> Vector3<f64> {
    let mut left = lookahead_m;
    for w in path.windows(2) {
        let seg = (w[1] - w[0]).norm();
        if seg >= left && seg > 0.0 {
            return w[0] + (w[1] - w[0]) * (left / seg);
        }
        left -= seg;
    }
    *path.last().expect("non-empty path")
}

/// Arc lengths along `path` at the times `k·dt_s`, `k = 0..=steps`, of a point that starts
/// at `path[0]` and moves along the path no faster than `speed_mps`, and no further than a
/// rest-to-rest move within the per-axis acceleration limits `accel_mps2` could take it:
/// at time `t` its offset from the start on axis `i` stays within `accel_i t² / 4` (full
/// acceleration for `t/2`, full braking for the rest). A steep stretch under a small
/// vertical limit is taken slowly. The point moves on in steps of at most 1 cm and stops
/// where the next one would break a bound (found to 10 µm).
pub fn paced_along(
    path: &[Vector3<f64>],
    speed_mps: f64,
    accel_mps2: &Vector3<f64>,
    dt_s: f64,
    steps: usize,
) -> Vec<f64> {
    const STEP_M: f64 = 0.01;
    let p0 = path[0];
    let length: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    let mut out = Vec::with_capacity(steps + 1);
    let mut s = 0.0;
    out.push(s);
    for k in 1..=steps {
        let t = k as f64 * dt_s;
        let reach = accel_mps2 * (0.25 * t * t);
        let within = |s: f64| {
            let d = point_along(path, s) - p0;
            (0..3).all(|i| d[i].abs() <= reach[i])
        };
        let end = (s + speed_mps * dt_s).min(length);
        while s < end {
            let next = (s + STEP_M).min(end);
            if within(next) {
                s = next;
                continue;
            }
            // The bound is crossed within this centimetre: find where, to 10 µm.
            let mut hi = next;
            while hi - s > 1e-5 {
                let mid = 0.5 * (s + hi);
                if within(mid) {
                    s = mid;
                } else {
                    hi = mid;
                }
            }
            break;
        }
        out.push(s);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Shape;

    #[test]
    fn finds_a_way_around_a_wall_and_none_through_a_closed_one() {
        let mut g = GuidanceGrid::new(Vector3::zeros(), Vector3::new(10.0, 10.0, 4.0), 0.5);
        // Wall across y = 5 (beyond the grid's x = 0 edge) with a gap at x > 8.
        g.mark(&Obstacle {
            center: Vector3::new(3.75, 5.0, 2.0),
            shape: Shape::Box {
                half_extents: Vector3::new(4.25, 0.3, 3.0),
            },
        });
        let p = g
            .search(&Vector3::new(2.0, 1.0, 2.0), &Vector3::new(2.0, 9.0, 2.0))
            .expect("path around the wall");
        assert!(p.iter().any(|q| q.x > 7.9), "{p:?}");
        // Close the gap.
        g.mark(&Obstacle {
            center: Vector3::new(9.0, 5.0, 2.0),
            shape: Shape::Box {
                half_extents: Vector3::new(1.5, 0.3, 3.0),
            },
        });
        assert!(
            g.search(&Vector3::new(2.0, 1.0, 2.0), &Vector3::new(2.0, 9.0, 2.0))
                .is_none()
        );
    }

    #[test]
    fn a_search_answers_the_same_whatever_was_searched_before_on_its_thread() {
        // The A* arrays are reused between searches: a search after others (on this grid,
        // on a grid of another size, one that found nothing) equals the first.
        let wall = Obstacle {
            center: Vector3::new(3.75, 5.0, 2.0),
            shape: Shape::Box {
                half_extents: Vector3::new(4.25, 0.3, 3.0),
            },
        };
        let mut g = GuidanceGrid::new(Vector3::zeros(), Vector3::new(10.0, 10.0, 4.0), 0.5);
        g.mark(&wall);
        let (a, b) = (Vector3::new(2.0, 1.0, 2.0), Vector3::new(2.0, 9.0, 2.0));
        let first = g.search(&a, &b).expect("path around the wall");
        let mut other = GuidanceGrid::new(Vector3::zeros(), Vector3::new(12.0, 12.0, 3.0), 0.25);
        other.mark(&wall);
        assert!(other.search(&b, &a).is_some());
        let mut closed = g.clone();
        closed.mark(&Obstacle {
            center: Vector3::new(9.0, 5.0, 2.0),
            shape: Shape::Box {
                half_extents: Vector3::new(1.5, 0.3, 3.0),
            },
        });
        assert!(closed.search(&a, &b).is_none());
        assert!(g.search(&b, &a).is_some());
        assert_eq!(g.search(&a, &b).expect("path again"), first);
    }

    #[test]
    fn a_start_wedged_between_walls_leaves_the_way_it_can_fly() {
        // Two walls 1.07 m apart (x in [3.5, 6.5]); a vehicle of radius 0.5 between them
        // keeps 0.52 m from A and 0.55 m from B, but every cell of the slot is blocked
        // (their centres lie within 0.5 m of a wall). The goal is beyond wall B.
        let wall = |y0: f64, y1: f64| Obstacle {
            center: Vector3::new(5.0, 0.5 * (y0 + y1), 2.0),
            shape: Shape::Box {
                half_extents: Vector3::new(1.5, 0.5 * (y1 - y0), 12.0),
            },
        };
        let mut g = GuidanceGrid::new(Vector3::zeros(), Vector3::new(10.0, 10.0, 4.0), 0.5);
        g.mark_grown(&wall(3.2, 3.9), 0.5);
        g.mark_grown(&wall(4.97, 5.05), 0.5);
        let from = Vector3::new(5.0, 4.42, 2.0);
        let to = Vector3::new(5.0, 8.0, 2.0);
        let p = g.search(&from, &to).expect("a path around the walls");
        // The nearest free cell is across wall B (y = 6); the path must not jump there
        // but leave along the slot and go around the wall's end.
        assert!(g.segment_clear(&from, &p[1]), "{:?}", &p[..3]);
        assert!(p[1].y < 4.97, "{:?}", &p[..3]);
        assert!(p.iter().any(|q| q.x < 3.1 || q.x > 6.9), "{p:?}");
        assert!(!g.segment_clear(&from, &Vector3::new(5.0, 6.0, 2.0)));
    }

    #[test]
    fn a_diagonal_step_does_not_squeeze_between_two_blocked_cells() {
        // One layer of 0.5 m cells; two small posts grown by 0.3 m block the cells at
        // (1.0, 1.5) and (1.5, 1.0) only. From (1, 1) to (1.5, 1.5) the straight step
        // passes within 0.28 m of both: the path must go around one of them.
        let mut g = GuidanceGrid::new(Vector3::zeros(), Vector3::new(3.0, 3.0, 0.0), 0.5);
        let post = |x: f64, y: f64| Obstacle {
            center: Vector3::new(x, y, 0.0),
            shape: Shape::Box {
                half_extents: Vector3::new(0.05, 0.05, 1.0),
            },
        };
        g.mark_grown(&post(1.0, 1.5), 0.3);
        g.mark_grown(&post(1.5, 1.0), 0.3);
        let (a, b) = (Vector3::new(1.0, 1.0, 0.0), Vector3::new(1.5, 1.5, 0.0));
        let p = g.search(&a, &b).expect("a way around the posts");
        let diagonal = p
            .windows(2)
            .any(|w| (w[0] - a).norm() < 1e-9 && (w[1] - b).norm() < 1e-9);
        assert!(!diagonal && p.len() >= 4, "{p:?}");
    }

    #[test]
    fn point_along_interpolates() {
        let path = [
            Vector3::zeros(),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(1.0, 2.0, 0.0),
        ];
        assert!((point_along(&path, 2.0) - Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-12);
        assert_eq!(point_along(&path, 10.0), path[2]);
    }

    #[test]
    fn a_paced_guess_keeps_each_axis_within_a_rest_to_rest_move() {
        // Level for 1 m, then a 45° dive of 2 m: 3 m/s² horizontal, 0.5 m/s² vertical.
        let path = [
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(0.0, 1.0, 5.0),
            Vector3::new(0.0, 3.0, 3.0),
            Vector3::new(0.0, 20.0, 3.0),
        ];
        let a = Vector3::new(3.0, 3.0, 0.5);
        let (dt, v) = (0.2, 2.0);
        let s = paced_along(&path, v, &a, dt, 30);
        assert_eq!(s.len(), 31);
        assert_eq!(s[0], 0.0);
        for k in 1..=30 {
            let t = k as f64 * dt;
            let d = point_along(&path, s[k]) - path[0];
            assert!(s[k] >= s[k - 1] && s[k] - s[k - 1] <= v * dt + 1e-12);
            for i in 0..3 {
                assert!(d[i].abs() <= a[i] * t * t / 4.0 + 1e-12, "knot {k}: {d:?}");
            }
        }
        // First second: the horizontal bound 0.75 t² rules (0.03 m after 0.2 s).
        assert!((s[1] - 0.03).abs() < 1e-4, "{}", s[1]);
        // On the dive the vertical bound 0.125 t² rules: 2 m down takes 4 s.
        let z_at = |k: usize| point_along(&path, s[k]).z;
        assert!(z_at(15) > 3.0 + 0.1, "{}", z_at(15));
        assert!(
            z_at(30) < 3.0 + 1e-9 && s[30] > 5.0,
            "{} {}",
            z_at(30),
            s[30]
        );
        // Past the dive at full speed again.
        assert!(s[30] - s[29] > v * dt - 0.0101, "{}", s[30] - s[29]);
    }
}
