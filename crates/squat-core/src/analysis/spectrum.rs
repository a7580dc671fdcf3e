//! The spectrum of a loop: its eigenvalues (bounded Schur iterations) and each
//! eigenvalue's split between the position and the attitude states.

use nalgebra::{Complex, DMatrix};

use super::CONTOUR_POINTS;

pub(super) fn eigenvalues(a: &DMatrix<f64>) -> Vec<Complex<f64>> {
    if a.nrows() == 0 {
        return Vec::new();
    }
    // nalgebra's plain `complex_eigenvalues` iterates without bound, and its QR iteration
    // can stall on exactly structured matrices (identical decoupled axes, exact Jordan
    // blocks). Bounded tries; on a stall, the same spectrum through a fixed similarity
    // transform (T A T⁻¹, T = I + a small fixed pseudo-random matrix) that breaks the
    // structure.
    let n = a.nrows();
    let attempt = |m: &DMatrix<f64>| {
        nalgebra::linalg::Schur::try_new(m.clone(), f64::EPSILON, 2000)
            .map(|s| s.complex_eigenvalues().iter().copied().collect::<Vec<_>>())
    };
    if let Some(e) = attempt(a) {
        return e;
    }
    let mut seed = 0x9E37_79B9_7F4A_7C15_u64;
    for _ in 0..4 {
        let t = DMatrix::from_fn(n, n, |i, j| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let r = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            if i == j { 1.0 + 1e-3 * r } else { 1e-3 * r }
        });
        if let Some(inv) = t.clone().try_inverse()
            && let Some(e) = attempt(&(&t * a * inv))
        {
            return e;
        }
    }
    // Not reached in practice; NaN poles make the verdict "unstable" rather than a hang.
    vec![Complex::new(f64::NAN, 0.0); n]
}

pub(super) fn as_pairs(eigs: &[Complex<f64>]) -> Vec<[f64; 2]> {
    let mut v: Vec<[f64; 2]> = eigs.iter().map(|z| [z.re, z.im]).collect();
    v.sort_by(|a, b| b[0].total_cmp(&a[0]).then(b[1].total_cmp(&a[1])));
    v
}

/// Share of each eigenvalue's participation carried by the states `pos`: the diagonal of
/// the spectral projector of its cluster, P = (1/2πi) ∮ (sI − A)⁻¹ ds, by the trapezoidal
/// rule on a circle around the cluster (exponentially accurate).
pub(super) fn position_participation(
    a: &DMatrix<f64>,
    eigs: &[Complex<f64>],
    pos: &[usize],
    rel_tol: f64,
    skip_below: f64,
) -> Vec<f64> {
    let n = a.nrows();
    let scale = eigs.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let tol = rel_tol * (1.0 + scale);
    let mut cluster_of = vec![usize::MAX; eigs.len()];
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    for i in 0..eigs.len() {
        if cluster_of[i] != usize::MAX {
            continue;
        }
        // Single-link: everything within `tol` of a member joins.
        let id = clusters.len();
        let mut members = vec![i];
        cluster_of[i] = id;
        let mut k = 0;
        while k < members.len() {
            let m = members[k];
            for j in 0..eigs.len() {
                if cluster_of[j] == usize::MAX && (eigs[j] - eigs[m]).norm() < tol {
                    cluster_of[j] = id;
                    members.push(j);
                }
            }
            k += 1;
        }
        clusters.push(members);
    }
    let a_c: DMatrix<Complex<f64>> = a.map(|x| Complex::new(x, 0.0));
    let mut share = vec![0.5; eigs.len()];
    for members in &clusters {
        // Clusters at or below `skip_below` in modulus are left unsplit (0.5): each contour
        // costs O(n³) per point.
        if members.iter().all(|&i| eigs[i].norm() <= skip_below) {
            continue;
        }
        let center = members.iter().map(|&i| eigs[i]).sum::<Complex<f64>>() / members.len() as f64;
        let spread = members
            .iter()
            .map(|&i| (eigs[i] - center).norm())
            .fold(0.0, f64::max);
        let outside = (0..eigs.len())
            .filter(|j| !members.contains(j))
            .map(|j| (eigs[j] - center).norm())
            .fold(f64::INFINITY, f64::min);
        let radius = if outside.is_finite() && outside > spread {
            spread + 0.5 * (outside - spread)
        } else {
            spread + tol
        }
        .max(1e-9);
        let mut diag = vec![Complex::new(0.0, 0.0); n];
        let mut ok = true;
        for m in 0..CONTOUR_POINTS {
            let theta = std::f64::consts::TAU * (m as f64 + 0.5) / CONTOUR_POINTS as f64;
            let dz = Complex::from_polar(radius, theta);
            let s = center + dz;
            let mut shifted = -a_c.clone();
            for k in 0..n {
                shifted[(k, k)] += s;
            }
            match shifted.try_inverse() {
                Some(inv) => {
                    for (k, d) in diag.iter_mut().enumerate() {
                        *d += inv[(k, k)] * dz / CONTOUR_POINTS as f64;
                    }
                }
                None => {
                    ok = false;
                    break;
                }
            }
        }
        let total: f64 = diag.iter().map(|d| d.re).sum();
        let in_pos: f64 = pos.iter().map(|&k| diag[k].re).sum();
        let f = in_pos / total;
        if ok && f.is_finite() {
            for &i in members {
                share[i] = f;
            }
        }
    }
    share
}
