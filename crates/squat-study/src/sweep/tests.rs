//! Tests of the sweep's plan, flights and statistics.

use super::*;

/// Empty outcomes of `flights` flights, two samples a point (flight f is point f / 2).
pub(super) fn two_samples_a_point(flights: usize) -> Vec<Outcome> {
    (0..flights)
        .map(|f| Outcome {
            flight: f,
            point: f / 2,
            fields: Vec::new(),
            error: None,
        })
        .collect()
}

fn plan() -> StudyPlan {
    StudyPlan {
        grids: vec![
            Grid::parse("controller.lambda=[20,80]").unwrap(),
            Grid::parse("controller.k=10..30:3").unwrap(),
        ],
        varies: vec![Vary::parse("sim.model_error=uniform(-0.1,0.1)").unwrap()],
        samples: 2,
        seed: 5,
    }
}

#[test]
fn flights_run_through_the_grid_last_key_fastest() {
    let p = plan();
    assert_eq!(p.points(), 6);
    assert_eq!(p.flights(), 12);
    let f = p.flight(7);
    assert_eq!((f.point, f.sample), (3, 1));
    assert_eq!(f.sets[0], "controller.lambda=80");
    assert_eq!(f.sets[1], "controller.k=10");
    assert!(f.sets[2].starts_with("sim.model_error="));
    // Sample 1 draws the same at every grid point.
    assert_eq!(p.flight(1).sampled, f.sampled);
    assert_ne!(p.flight(0).sampled, f.sampled);
    assert_eq!(
        p.columns(),
        [
            "flight",
            "grid_point",
            "sample",
            "controller.lambda",
            "controller.k",
            "sim.model_error"
        ]
    );
}

#[test]
fn seed_grids_fold_into_the_samples() {
    let p = StudyPlan {
        grids: vec![
            Grid::parse("controller.k=[1,2]").unwrap(),
            Grid::parse("world.random_forest.seed=0..2:3").unwrap(),
            Grid::parse("planner.model=[integrator,quadrotor]").unwrap(),
        ],
        samples: 2,
        ..StudyPlan::default()
    };
    let r = Reduced::of(&p).unwrap();
    assert_eq!(r.over, ["world.random_forest.seed"]);
    assert_eq!(r.plan.grids.len(), 2);
    assert_eq!(r.plan.samples, 6);
    assert_eq!(r.plan.flights(), p.flights());
    for point in 0..p.points() {
        let full = p.point_values(point);
        let reduced = r.plan.point_values(r.point_of(point));
        assert_eq!(
            (full[0], full[2]),
            (reduced[0], reduced[1]),
            "point {point}"
        );
    }
    // Regrouped outcomes come grouped by reduced point, in flight order within.
    let g = r.regroup(&two_samples_a_point(p.flights()));
    let groups = group_by_point(&g);
    assert_eq!(groups.len(), 4);
    assert!(groups.iter().all(|g| g.len() == 6));
    assert!(
        g.windows(2)
            .all(|w| (w[0].point, w[0].flight) < (w[1].point, w[1].flight))
    );
    // No seed grid, or nothing but seeds: nothing to fold.
    assert!(Reduced::of(&plan()).is_none());
    let only = StudyPlan {
        grids: vec![Grid::parse("world.random_forest.seed=0..2:3").unwrap()],
        samples: 1,
        ..StudyPlan::default()
    };
    assert!(Reduced::of(&only).is_none());
}

#[test]
fn shards_partition_the_flights_in_order() {
    let p = plan();
    for n in 1..=15 {
        let mut next = 0;
        for k in 1..=n {
            let r = p.shard(k, n);
            assert_eq!(r.start, next);
            next = r.end;
        }
        assert_eq!(next, p.flights());
    }
}

#[test]
fn stats_and_cells() {
    let s = metric_stats(&[3.0, f64::NAN, 1.0, 2.0, 10.0], false).unwrap();
    assert_eq!((s.best, s.worst, s.median), (1.0, 10.0, 2.5));
    assert!((s.p90 - 7.9).abs() < 1e-12, "{}", s.p90);
    assert_eq!(s.mean, 4.0);
    let h = metric_stats(&[0.1, 0.5], true).unwrap();
    assert_eq!((h.best, h.worst), (0.5, 0.1));
    assert!(metric_stats(&[f64::INFINITY], false).is_none());
    assert_eq!(csv_cell("a,b"), "\"a,b\"");
    assert_eq!(csv_cell("say \"x\""), "\"say \"\"x\"\"\"");
    assert_eq!(csv_cell("plain"), "plain");
}

#[test]
fn checks_name_the_flag_and_know_integer_keys() {
    let study = StudyScenario::load(Path::new("forest"), None, &[]).unwrap();
    assert_eq!(study.key_kind("world.random_forest.seed"), KeyKind::Integer);
    assert_eq!(study.key_kind("controller.kp"), KeyKind::Other);
    assert_eq!(
        study.number_at("controller.kp"),
        Some(study.base.controller.kp)
    );
    let bad = StudyPlan {
        varies: vec![Vary::parse("world.random_forest.seed=uniform(0,9)").unwrap()],
        samples: 1,
        ..StudyPlan::default()
    };
    assert!(bad.check(&study).unwrap_err().contains("choice"));
    let ok = StudyPlan {
        varies: vec![Vary::parse("world.random_forest.seed=choice(1,2)").unwrap()],
        samples: 1,
        ..StudyPlan::default()
    };
    ok.check(&study).unwrap();
}
