//! Explicit one-step schemes for an ODE `ẋ = f(x)` held over one step: the one classical
//! fourth-order Runge–Kutta scheme ([`rk4_step`]) and explicit Euler ([`euler_step`]).
//!
//! Users: the rigid body's step ([`RigidBody::step`](super::RigidBody::step), which the
//! plant and formulation 2's prediction model both take), the forward-mode sensitivities of
//! that step (`planning::quadrotor::model`), and the tracking-error ODE of the tube
//! (`planning::tube`).
//!
//! The scheme asks of a state only what [`OdeState`] provides: `x + h·k` and the RK4 sum
//! `k1 + 2 k2 + 2 k3 + k4`. Each implementor fixes its own order of floating-point
//! operations, so a caller's arithmetic is exactly what the implementation of its state type
//! writes; [`rk4_step`] adds only the step fractions `h / 2` and `h / 6`.

use nalgebra::SMatrix;

/// A state that an explicit Runge–Kutta scheme can advance, with `Rate` its time
/// derivative (units of the state per second).
pub trait OdeState: Sized {
    /// The time derivative `ẋ`.
    type Rate;

    /// `self + rate · h`, `h` in seconds.
    fn advanced(&self, rate: &Self::Rate, h: f64) -> Self;

    /// The unscaled RK4 weighted sum `k1 + 2 k2 + 2 k3 + k4` (its order of operations is
    /// the implementor's).
    fn rk4_sum(k1: &Self::Rate, k2: &Self::Rate, k3: &Self::Rate, k4: &Self::Rate) -> Self::Rate;
}

/// One classical RK4 step of `h` seconds of `ẋ = f(x)`:
/// `k1 = f(x)`, `k2 = f(x + k1·(h/2))`, `k3 = f(x + k2·(h/2))`, `k4 = f(x + k3·h)`,
/// `x⁺ = x + (k1 + 2 k2 + 2 k3 + k4)·(h/6)` (the sum as [`OdeState::rk4_sum`] writes it).
///
/// No projection is applied: a caller whose state lives on a manifold (a unit quaternion)
/// renormalises the result itself.
#[inline(always)]
pub fn rk4_step<X: OdeState>(x: &X, h: f64, mut f: impl FnMut(&X) -> X::Rate) -> X {
    // `h / 2.0` and `h * 0.5` are the same number in IEEE arithmetic (both correctly rounded
    // from the same exact value), so callers that wrote either get the same bits.
    let half = h / 2.0;
    let k1 = f(x);
    let k2 = f(&x.advanced(&k1, half));
    let k3 = f(&x.advanced(&k2, half));
    let k4 = f(&x.advanced(&k3, h));
    x.advanced(&X::rk4_sum(&k1, &k2, &k3, &k4), h / 6.0)
}

/// One explicit Euler step of `h` seconds of `ẋ = f(x)`: `x⁺ = x + f(x)·h`.
#[inline(always)]
pub fn euler_step<X: OdeState>(x: &X, h: f64, mut f: impl FnMut(&X) -> X::Rate) -> X {
    x.advanced(&f(x), h)
}

/// A fixed-size array, component by component: `x[i] + k[i]·h`, and the sum left to right,
/// `((k1 + 2 k2) + 2 k3) + k4`.
impl<const N: usize> OdeState for [f64; N] {
    type Rate = [f64; N];

    #[inline(always)]
    fn advanced(&self, rate: &Self::Rate, h: f64) -> Self {
        std::array::from_fn(|i| self[i] + rate[i] * h)
    }

    #[inline(always)]
    fn rk4_sum(k1: &Self::Rate, k2: &Self::Rate, k3: &Self::Rate, k4: &Self::Rate) -> Self::Rate {
        std::array::from_fn(|i| k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i])
    }
}

/// A statically sized nalgebra matrix (or vector), entry by entry: `x + k·h`, and the sum
/// left to right, `((k1 + k2·2) + k3·2) + k4`.
impl<const R: usize, const C: usize> OdeState for SMatrix<f64, R, C> {
    type Rate = SMatrix<f64, R, C>;

    #[inline(always)]
    fn advanced(&self, rate: &Self::Rate, h: f64) -> Self {
        self + rate * h
    }

    #[inline(always)]
    fn rk4_sum(k1: &Self::Rate, k2: &Self::Rate, k3: &Self::Rate, k4: &Self::Rate) -> Self::Rate {
        k1 + k2 * 2.0 + k3 * 2.0 + k4
    }
}

/// Two states stepped together (a state and its sensitivities, say), each by its own rules.
impl<A: OdeState, B: OdeState> OdeState for (A, B) {
    type Rate = (A::Rate, B::Rate);

    #[inline(always)]
    fn advanced(&self, rate: &Self::Rate, h: f64) -> Self {
        (self.0.advanced(&rate.0, h), self.1.advanced(&rate.1, h))
    }

    #[inline(always)]
    fn rk4_sum(k1: &Self::Rate, k2: &Self::Rate, k3: &Self::Rate, k4: &Self::Rate) -> Self::Rate {
        (
            A::rk4_sum(&k1.0, &k2.0, &k3.0, &k4.0),
            B::rk4_sum(&k1.1, &k2.1, &k3.1, &k4.1),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// The scheme written out as the textbook does, for arrays.
    fn textbook(x: &[f64; 2], h: f64, f: impl Fn(&[f64; 2]) -> [f64; 2]) -> [f64; 2] {
        let add = |a: &[f64; 2], k: &[f64; 2], s: f64| [a[0] + s * k[0], a[1] + s * k[1]];
        let k1 = f(x);
        let k2 = f(&add(x, &k1, h / 2.0));
        let k3 = f(&add(x, &k2, h / 2.0));
        let k4 = f(&add(x, &k3, h));
        std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    /// A damped oscillator with a cubic term: every stage matters.
    fn oscillator(x: &[f64; 2]) -> [f64; 2] {
        [x[1], -3.0 * x[0] - 0.4 * x[1] - 0.7 * x[0] * x[0] * x[0]]
    }

    #[test]
    fn arrays_step_bit_for_bit_as_the_textbook_writes_it() {
        let (mut a, mut b) = ([1.3, -0.2], [1.3, -0.2]);
        for _ in 0..1000 {
            a = rk4_step(&a, 0.013, oscillator);
            b = textbook(&b, 0.013, oscillator);
            assert_eq!(a, b);
        }
        assert!(a[0].abs() < 0.5, "{a:?}");
    }

    #[test]
    fn vectors_and_pairs_step_as_arrays_do() {
        let f = |x: &Vector2<f64>| {
            let d = oscillator(&[x.x, x.y]);
            Vector2::new(d[0], d[1])
        };
        let (mut a, mut v) = ([0.4, 2.0], Vector2::new(0.4, 2.0));
        let mut pair = ([0.4, 2.0], Vector2::new(0.4, 2.0));
        for _ in 0..500 {
            a = rk4_step(&a, 0.02, oscillator);
            v = rk4_step(&v, 0.02, f);
            pair = rk4_step(&pair, 0.02, |(x, y)| (oscillator(x), f(y)));
            assert_eq!([v.x, v.y], a);
            assert_eq!(pair, (a, v));
        }
    }

    #[test]
    fn rk4_is_fourth_order_and_euler_first() {
        // ẋ = x from 1 over 1 s: the global error falls as h⁴ and h.
        let err = |n: u32, rk4: bool| {
            let h = 1.0 / n as f64;
            let mut x = [1.0];
            for _ in 0..n {
                x = if rk4 {
                    rk4_step(&x, h, |x| *x)
                } else {
                    euler_step(&x, h, |x| *x)
                };
            }
            (x[0] - std::f64::consts::E).abs()
        };
        let rk4_ratio = err(10, true) / err(20, true);
        let euler_ratio = err(100, false) / err(200, false);
        assert!((rk4_ratio - 16.0).abs() < 1.0, "{rk4_ratio}");
        assert!((euler_ratio - 2.0).abs() < 0.05, "{euler_ratio}");
    }
}
