//! Value checks the world generators share; each failure is the key and a message.

/// `Some(c)` must be ≥ 0 and finite.
pub(super) fn clearance(key: String, c: Option<f64>) -> Result<(), (String, String)> {
    match c {
        Some(c) if !(c >= 0.0 && c.is_finite()) => {
            Err((key, format!("must be ≥ 0 and finite, got {c}")))
        }
        _ => Ok(()),
    }
}

/// `p` must be a probability, in [0, 1].
pub(super) fn probability(key: String, p: f64) -> Result<(), (String, String)> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err((key, format!("must be in [0, 1], got {p}")))
    }
}

/// `r` must be `[lo, hi]` with `above < lo ≤ hi`, finite.
pub(super) fn range(key: String, r: [f64; 2], above: f64) -> Result<(), (String, String)> {
    if r[0] > above && r[1] >= r[0] && r[1].is_finite() {
        Ok(())
    } else {
        Err((
            key,
            format!("must be [lo, hi] with {above} < lo ≤ hi (finite), got {r:?}"),
        ))
    }
}
