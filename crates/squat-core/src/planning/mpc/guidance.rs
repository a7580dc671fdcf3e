//! The guidance of the receding-horizon loop: the A* grids with the known obstacles marked,
//! the stall that turns the guidance on, its intermediate goal and the first plan's guess.

use nalgebra::Vector3;

use super::{MpcPlanner, Progress};
use crate::planning::flown::ChainState;
use crate::planning::guidance::{GuidanceGrid, paced_along, point_along};

impl MpcPlanner {
    /// The guidance grid with every known obstacle marked (grown by
    /// [`MpcPlanner::guidance_keep_m`]).
    fn marked_grid(&mut self) -> &GuidanceGrid {
        let keep = self.guidance_keep_m();
        self.grid_grown_by(false, keep)
    }

    /// The guidance grid `loose` (grown by the collision radius alone) or the main one,
    /// grown by `keep_m`, with every known obstacle marked. A start's line of sight keeps
    /// what the plans keep: collision radius, tube and constraint margin.
    fn grid_grown_by(&mut self, loose: bool, keep_m: f64) -> &GuidanceGrid {
        let sight = self.keep_out_m() + self.cfg.constraint_margin_m - keep_m;
        let (slot, marked) = if loose {
            (&mut self.loose_grid, &mut self.loose_marked)
        } else {
            (&mut self.grid, &mut self.grid_marked)
        };
        let grid = slot.get_or_insert_with(|| {
            let (lo, hi) = self.bounds;
            let mut g = GuidanceGrid::new(lo, hi, self.cfg.guidance_cell_m);
            g.set_sight_margin(sight);
            // The plans keep the constraint margin from the bounds too: a path along a row
            // of cells on the bounds leads through gaps no plan can fly (forest seed 5,
            // formulation 2, 3 m sensing: under a horizontal cylinder 0.54 m above the
            // floor row, the planner hovered for good in the mouth of the gap).
            let m = self.cfg.constraint_margin_m;
            g.block_outside(&lo.add_scalar(m), &hi.add_scalar(-m));
            g
        });
        for (i, o) in self.world.obstacles.iter().enumerate() {
            if self.known[i] && !marked[i] {
                grid.mark_grown(o, keep_m);
                marked[i] = true;
            }
        }
        grid
    }

    /// The guidance path from `p` to the goal: through the grid grown by the whole keep-out
    /// where one exists, else (formulation 2, whose grid keeps the tube too) through the
    /// grid grown by the collision radius alone. The wider grid is conservative twice over
    /// (its inflated ellipsoids are supersets, and a cell is blocked by its centre), so a
    /// vehicle that flew into a pocket through a gap its plans could pass can find the
    /// pocket sealed in it: forest seeds 57 and 88 under model error 0.1 (a 0.16 m tube)
    /// and 25 in wind stopped there with "guidance search exhausted". The path is only the
    /// planner's intermediate goal; every plan still keeps the whole keep-out.
    ///
    /// With the path, how far along it the intermediate goal lies: the look-ahead
    /// ([`MpcPlanner::guidance_lookahead_m`]), or while the planner escapes a stall
    /// ([`MpcPlanner::escaping`]) only as far as `p` sees along the path through the grid
    /// that found it ([`GuidanceGrid::sight_along`]).
    fn guidance_search(&mut self, p: &Vector3<f64>) -> Option<(Vec<Vector3<f64>>, f64)> {
        let goal = self.goal;
        let look = self.guidance_lookahead_m();
        let sight = self.escape_from.is_some();
        let along = |grid: &GuidanceGrid, path: &[Vector3<f64>]| {
            if sight {
                grid.sight_along(path, look)
            } else {
                look
            }
        };
        let grid = self.marked_grid();
        if let Some(path) = grid.search(p, &goal) {
            let s = along(grid, &path);
            return Some((path, s));
        }
        let r = self.collision_radius_m;
        if self.guidance_keep_m() > r {
            let grid = self.grid_grown_by(true, r);
            if let Some(path) = grid.search(p, &goal) {
                let s = along(grid, &path);
                return Some((path, s));
            }
        }
        let grid = self.clearance_grid();
        let path = grid.search(p, &goal)?;
        let s = along(grid, &path);
        Some((path, s))
    }

    /// The guidance grid that blocks a cell only when none of its points keeps the keep-out
    /// from a known obstacle ([`GuidanceGrid::mark_by_clearance`]), searched when the grids
    /// that block by cell centre find no path. Those seal gaps a plan can pass: a gap
    /// between two trunks wider than twice the keep-out by less than a cell can hold no
    /// free cell centre (Poisson forests at 0.3 trees/m², formulation 2: "guidance search
    /// exhausted" 4 m into a forest with ways through). No path through this grid proves
    /// that none exists for the keep-out, so only then is the goal unreachable.
    fn clearance_grid(&mut self) -> &GuidanceGrid {
        let keep = self.keep_out_m();
        let grid = self.clear_grid.get_or_insert_with(|| {
            let (lo, hi) = self.bounds;
            let mut g = GuidanceGrid::new(lo, hi, self.cfg.guidance_cell_m);
            g.set_sight_margin(self.cfg.constraint_margin_m);
            // A cell is outside when none of its points is inside the bounds the plans keep.
            let m = self.cfg.constraint_margin_m - 0.5 * self.cfg.guidance_cell_m;
            g.block_outside(&lo.add_scalar(m), &hi.add_scalar(-m));
            g
        });
        for (i, o) in self.world.obstacles.iter().enumerate() {
            if self.known[i] && !self.clear_marked[i] {
                grid.mark_by_clearance(o, keep);
                self.clear_marked[i] = true;
            }
        }
        grid
    }

    /// First-plan guess ([`Replan::cold_guess`], the knot positions from the start's knot
    /// on, one step apart): the knots move along the guidance path at half the speed limit,
    /// or, `paced`, at up to half the speed limit but each no further from the start on any
    /// axis than a plan from rest could go and stop within that knot's time under the
    /// per-axis acceleration limits ([`paced_along`]). The first QP's obstacle cuts are
    /// linearised at these knots, so a guess that outruns the limits can pose tangent planes
    /// no plan reaches in time: forest seed 61's guidance path dives 1.75 m under an
    /// ellipsoid, and with a tube (0.56 m/s² of vertical acceleration left under model
    /// error 0.1) the cuts of the obstacle above asked for a descent no plan can make;
    /// every first plan from that guess, and from the hold, was infeasible. The unpaced
    /// guess is tried first: it serves the other worlds, whose flights stay as they were.
    pub(super) fn cold_guess(
        &mut self,
        x0: &ChainState,
        goal: &Vector3<f64>,
        paced: bool,
    ) -> Option<Vec<Vector3<f64>>> {
        let path = self.marked_grid().search(&x0.p, goal)?;
        let dt = self.cfg.dt_s();
        let speed = 0.5 * self.cfg.max_velocity_mps;
        let arc: Vec<f64> = if paced {
            let accel = Vector3::new(
                self.cfg.max_acceleration_mps2,
                self.cfg.max_acceleration_mps2,
                self.cfg.vertical_acceleration_mps2(),
            );
            paced_along(&path, speed, &accel, dt, self.cfg.steps)
        } else {
            (0..=self.cfg.steps)
                .map(|k| speed * dt * k as f64)
                .collect()
        };
        Some(arc.into_iter().map(|s| point_along(&path, s)).collect())
    }

    /// Whether the guidance is on and the plan starts of the last `stall_replans` replans
    /// have stayed within `stall_progress_m` of the one before them: the vehicle is not
    /// moving along the guidance path. A formulation whose few iterations per replan end
    /// on no plan that passes its check again and again (formulation 2 warm-starts each
    /// replan from the plan in hand, here the hover) would hold it there for good.
    pub(super) fn stuck(&self) -> bool {
        self.stuck_for(self.cfg.stall_replans)
    }

    /// Whether the guidance is on and the plan starts of the last `w` replans have stayed
    /// within `stall_progress_m` of the one before them.
    fn stuck_for(&self, w: usize) -> bool {
        if !self.guidance_on || self.starts.len() <= w {
            return false;
        }
        let recent = &self.starts[self.starts.len() - w - 1..];
        recent
            .iter()
            .all(|p| (p - recent[0]).norm() < self.cfg.stall_progress_m)
    }

    /// How far along the guidance path its intermediate goal lies, m: four fifths of what
    /// the sensing sphere leaves beyond the keep-out, but never further than a plan covers
    /// at half the speed limit over its horizon (the pace of the first plan's guess). A
    /// sensing sphere larger than that (the whole map known) put the intermediate goal at
    /// the far end of the path, the goal itself, and the guidance no longer led anywhere:
    /// forest seeds 0–19 with `sensing_radius_m = 60` hovered in front of the first
    /// obstacle across the straight line in 9 (formulation 1) and 12 (formulation 2) of 20
    /// flights. (A cap from the acceleration limits shrinks with a tracking tube, which
    /// leaves little vertical acceleration: the guidance then crept along at 1 m/s.)
    fn guidance_lookahead_m(&self) -> f64 {
        let reach = 0.5 * self.cfg.max_velocity_mps * self.cfg.horizon_s;
        let sensed = (self.cfg.sensing_radius_m - self.keep_out_m()) * 0.8;
        sensed.min(reach).max(self.cfg.guidance_cell_m)
    }

    /// Whether the planner is escaping a stall: it follows the guidance path only as far
    /// as it sees along it, until it is nearer the goal than it ever was before the stall.
    pub fn escaping(&self) -> bool {
        self.escape_from.is_some()
    }

    /// Replans without movement after which the planner escapes: `stall_escape_s` of
    /// replans, at least `stall_replans`.
    fn escape_replans(&self) -> usize {
        let n = (self.cfg.stall_escape_s / self.cfg.replan_period_s).ceil();
        (n.min(1e6) as usize).max(self.cfg.stall_replans)
    }

    /// Start or end the escape from a stall at the plan start `p`. The escape starts when
    /// the guidance is on and the plan starts have not moved for `stall_escape_s`
    /// ([`MpcPlanner::escape_replans`]; a shorter wait escaped from stalls the vehicle
    /// would have left by itself, and made flights slower): a plan is pulled straight towards its
    /// intermediate goal, so one the look-ahead puts around a corner of the path pulls it
    /// into the corner, where it hovers for good (forest seed 9, formulation 2, 10 m
    /// sensing: under a horizontal cylinder the path climbs over). While it escapes, the
    /// intermediate goal is the furthest point along the path that the start sees
    /// ([`GuidanceGrid::sight_along`]): out of a pocket the way it came, around the corner
    /// step by step. The escape ends, and the look-ahead returns, once the distance to the
    /// goal is `stall_progress_m` below the smallest it was before the stall: the pull
    /// towards the goal no longer leads back into the trap.
    fn update_escape(&mut self, p: &Vector3<f64>) {
        let d = (p - self.goal).norm();
        let w = self.escape_replans();
        match self.escape_from {
            None if self.stuck_for(w) => {
                let n = self.history.len().saturating_sub(w + 1);
                let best = self.history[..n].iter().copied().fold(d, f64::min);
                self.escape_from = Some(best);
                self.stats.stall_escapes += 1;
            }
            Some(best) if d < best - self.cfg.stall_progress_m => self.escape_from = None,
            _ => {}
        }
    }

    pub(super) fn update_guidance(&mut self, p: &Vector3<f64>) {
        if !self.cfg.guidance {
            return;
        }
        let w = self.cfg.stall_replans;
        if !self.guidance_on && self.history.len() > w {
            let h = &self.history;
            let before = h[..h.len() - w]
                .iter()
                .cloned()
                .fold(f64::INFINITY, f64::min);
            let recent = h[h.len() - w..]
                .iter()
                .cloned()
                .fold(f64::INFINITY, f64::min);
            if before - recent < self.cfg.stall_progress_m {
                self.guidance_on = true;
            }
        }
        if !self.guidance_on {
            return;
        }
        self.update_escape(p);
        match self.guidance_search(p) {
            Some((path, along_m)) => {
                let target = point_along(&path, along_m);
                self.guidance_goal = Some(target);
                self.guidance_path = path;
            }
            None => {
                self.guidance_goal = None;
                self.guidance_path.clear();
                let reason =
                    "no path to the goal through the known obstacles (guidance search exhausted)"
                        .to_string();
                self.stats.stop_reason = Some(reason.clone());
                self.stats.goal_unreachable = true;
                self.progress = Progress::Stopped(reason);
            }
        }
    }
}
