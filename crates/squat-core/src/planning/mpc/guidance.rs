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
            let mut g = GuidanceGrid::new(self.bounds.0, self.bounds.1, self.cfg.guidance_cell_m);
            g.set_sight_margin(sight);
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
    fn guidance_search(&mut self, p: &Vector3<f64>) -> Option<Vec<Vector3<f64>>> {
        let goal = self.goal;
        if let Some(path) = self.marked_grid().search(p, &goal) {
            return Some(path);
        }
        let r = self.collision_radius_m;
        if self.guidance_keep_m() <= r {
            return None;
        }
        self.grid_grown_by(true, r).search(p, &goal)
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
        let w = self.cfg.stall_replans;
        if !self.guidance_on || self.starts.len() <= w {
            return false;
        }
        let recent = &self.starts[self.starts.len() - w - 1..];
        recent
            .iter()
            .all(|p| (p - recent[0]).norm() < self.cfg.stall_progress_m)
    }

    /// How far along the guidance path its intermediate goal lies, m: four fifths of what
    /// the sensing sphere leaves beyond the keep-out, but never further than one plan can
    /// fly from rest and stop again within its horizon ([`plan_reach_m`]). A sensing sphere
    /// larger than that (the whole map known) put the intermediate goal at the far end of
    /// the path, the goal itself, and the guidance no longer led anywhere: forest seeds
    /// 0–19 with `sensing_radius_m = 60` hovered in front of the first obstacle across the
    /// straight line in 9 (formulation 1) and 12 (formulation 2) of 20 flights.
    fn guidance_lookahead_m(&self) -> f64 {
        let reach = plan_reach_m(
            self.cfg.max_velocity_mps,
            self.cfg
                .max_acceleration_mps2
                .min(self.cfg.vertical_acceleration_mps2()),
            self.cfg.horizon_s,
        );
        let sensed = (self.cfg.sensing_radius_m - self.keep_out_m()) * 0.8;
        sensed.min(reach).max(self.cfg.guidance_cell_m)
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
        match self.guidance_search(p) {
            Some(path) => {
                let look = self.guidance_lookahead_m();
                let target = point_along(&path, look);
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
                self.progress = Progress::Stopped(reason);
            }
        }
    }
}

/// The furthest a rest-to-rest move along one axis goes within `horizon_s` under the speed
/// limit `v_mps` and the acceleration limit `a_mps2`, m: a triangular speed profile when
/// the horizon is too short to reach the speed limit, else a trapezoidal one.
pub(super) fn plan_reach_m(v_mps: f64, a_mps2: f64, horizon_s: f64) -> f64 {
    if horizon_s * a_mps2 <= 2.0 * v_mps {
        a_mps2 * horizon_s * horizon_s / 4.0
    } else {
        v_mps * (horizon_s - v_mps / a_mps2)
    }
}
