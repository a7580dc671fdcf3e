//! Whether a world has a way from a start to a goal for a sphere of a given radius, decided
//! on two guidance grids of the whole world known: one that blocks a cell by its centre
//! (a path of free centres keeps the radius at every centre: a way, up to what the steps
//! between centres cut off), and one that blocks a cell only when none of its points keeps
//! the radius ([`GuidanceGrid::mark_by_clearance`]: no path there proves that there is no
//! way). README's benchmark reports by it where a generator's density stops having a way
//! (tests/traps.rs checks the densest Poisson world it names).

use nalgebra::Vector3;

use super::guidance::GuidanceGrid;
use crate::world::World;

/// What the two grids say about a way.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Way {
    /// The grid that blocks by cell centre has a path.
    Found,
    /// Only the grid that blocks by true clearance has one: a way may exist through gaps
    /// narrower than a cell leaves to its centres.
    Unsure,
    /// Not even the grid that blocks by true clearance has one: no way exists.
    None,
}

/// [`Way`] from `from` to `to` in `world` (every obstacle known) for a sphere that keeps
/// `keep_m` from every obstacle and from the bounds, on grids of `cell_m` cubes.
pub fn way_through(
    world: &World,
    from: &Vector3<f64>,
    to: &Vector3<f64>,
    keep_m: f64,
    cell_m: f64,
) -> Way {
    let lo = world.bounds_min.add_scalar(keep_m);
    let hi = world.bounds_max.add_scalar(-keep_m);
    let mut centre = GuidanceGrid::new(lo, hi, cell_m);
    centre.block_outside(&lo, &hi);
    let mut clear = GuidanceGrid::new(lo, hi, cell_m);
    clear.block_outside(&lo.add_scalar(-0.5 * cell_m), &hi.add_scalar(0.5 * cell_m));
    for o in &world.obstacles {
        centre.mark_grown(o, keep_m);
        clear.mark_by_clearance(o, keep_m);
    }
    if centre.search(from, to).is_some() {
        Way::Found
    } else if clear.search(from, to).is_some() {
        Way::Unsure
    } else {
        Way::None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Obstacle, Shape};

    fn wall(x0: f64, x1: f64) -> Obstacle {
        Obstacle {
            center: Vector3::new(0.5 * (x0 + x1), 5.0, 2.0),
            shape: Shape::Box {
                half_extents: Vector3::new(0.5 * (x1 - x0), 0.2, 5.0),
            },
        }
    }

    #[test]
    fn a_gap_no_cell_centre_fits_is_a_way_only_to_the_clearance_grid() {
        // A wall across the room from floor to ceiling with one gap 1.2 m wide at
        // x ∈ [4.35, 5.55]: a sphere of 0.55 m passes it with 5 cm to spare, but the free
        // interval of centres, [4.90, 5.00], holds no centre of the 0.5 m lattice (4.75,
        // 5.25).
        let bounds = (Vector3::zeros(), Vector3::new(10.0, 10.0, 4.0));
        let world = World {
            bounds_min: bounds.0,
            bounds_max: bounds.1,
            obstacles: vec![wall(-1.0, 4.35), wall(5.55, 11.0)],
        };
        let (a, b) = (Vector3::new(5.0, 1.0, 2.0), Vector3::new(5.0, 9.0, 2.0));
        let lo = bounds.0.add_scalar(0.55);
        let origin_x = GuidanceGrid::new(lo, bounds.1.add_scalar(-0.55), 0.5)
            .center(0)
            .x;
        // The lattice's x centres are origin + k/2: none in [4.90, 5.00].
        let k = ((4.90 - origin_x) / 0.5).ceil();
        assert!(origin_x + 0.5 * k > 5.00, "{origin_x}");
        assert_eq!(way_through(&world, &a, &b, 0.55, 0.5), Way::Unsure);
        // Wider by 0.5 m the centre grid finds it; 0.2 m wide, neither does (a grid that
        // blocked by the centre's distance less half the diagonal would still see a way).
        let wide = World {
            obstacles: vec![wall(-1.0, 3.9), wall(5.6, 11.0)],
            ..world.clone()
        };
        assert_eq!(way_through(&wide, &a, &b, 0.55, 0.5), Way::Found);
        let closed = World {
            obstacles: vec![wall(-1.0, 4.6), wall(4.8, 11.0)],
            ..world
        };
        assert_eq!(way_through(&closed, &a, &b, 0.55, 0.5), Way::None);
    }
}
