//! Smoothly blended piecewise-constant signals: the commanded speed, turn rate and vertical
//! speed of a trajectory. Each change between legs is a quintic "smootherstep" of finite width,
//! so the signal is C2 (accelerations and body rates stay continuous) and its integral after a
//! blend equals the integral of the unblended step (the blend is antisymmetric about its centre).

/// One blended change of a signal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blend {
    /// Centre of the change (s); the unblended step happens here.
    pub centre_s: f64,
    /// Size of the change.
    pub delta: f64,
    /// Width of the blend (s), > 0.
    pub width_s: f64,
}

/// A signal `initial + sum of blended steps`, with closed-form derivatives and integral.
#[derive(Clone, Debug, PartialEq)]
pub struct BlendedSignal {
    initial: f64,
    blends: Vec<Blend>,
}

/// `S(x) = 6x^5 - 15x^4 + 10x^3` on [0, 1]: zero first and second derivatives at both ends.
fn smootherstep(x: f64) -> f64 {
    x * x * x * (x * (6.0 * x - 15.0) + 10.0)
}
fn smootherstep_rate(x: f64) -> f64 {
    30.0 * x * x * (x - 1.0) * (x - 1.0)
}
fn smootherstep_accel(x: f64) -> f64 {
    60.0 * x * (2.0 * x - 1.0) * (x - 1.0)
}
/// `integral_0^x S = x^6 - 3x^5 + 5x^4/2`; equals 1/2 at x = 1.
fn smootherstep_integral(x: f64) -> f64 {
    x * x * x * x * (x * (x - 3.0) + 2.5)
}

impl Blend {
    /// Position inside the blend in [0, 1] (clamped).
    fn phase(&self, t: f64) -> f64 {
        ((t - (self.centre_s - 0.5 * self.width_s)) / self.width_s).clamp(0.0, 1.0)
    }
    fn start(&self) -> f64 {
        self.centre_s - 0.5 * self.width_s
    }
    fn end(&self) -> f64 {
        self.centre_s + 0.5 * self.width_s
    }
}

impl BlendedSignal {
    /// A signal starting at `initial`; `blends` must have positive widths and must not start
    /// before t = 0 (the integral is taken from 0). Callers (the trajectory planner) ensure both.
    pub fn new(initial: f64, blends: Vec<Blend>) -> Self {
        Self { initial, blends }
    }

    /// The signal's value at `t`.
    pub fn value(&self, t: f64) -> f64 {
        self.initial
            + self
                .blends
                .iter()
                .map(|b| b.delta * smootherstep(b.phase(t)))
                .sum::<f64>()
    }

    /// First time derivative at `t`.
    pub fn rate(&self, t: f64) -> f64 {
        self.blends
            .iter()
            .map(|b| b.delta * smootherstep_rate(b.phase(t)) / b.width_s)
            .sum()
    }

    /// Second time derivative at `t`.
    pub fn accel(&self, t: f64) -> f64 {
        self.blends
            .iter()
            .map(|b| b.delta * smootherstep_accel(b.phase(t)) / (b.width_s * b.width_s))
            .sum()
    }

    /// `integral_0^t value`.
    pub fn integral(&self, t: f64) -> f64 {
        let steps: f64 = self
            .blends
            .iter()
            .map(|b| {
                let part = if t <= b.start() {
                    0.0
                } else if t >= b.end() {
                    t - b.centre_s
                } else {
                    b.width_s * smootherstep_integral(b.phase(t))
                };
                b.delta * part
            })
            .sum();
        self.initial * t + steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal() -> BlendedSignal {
        BlendedSignal::new(
            2.0,
            vec![
                Blend {
                    centre_s: 10.0,
                    delta: 3.0,
                    width_s: 4.0,
                },
                Blend {
                    centre_s: 11.0,
                    delta: -1.5,
                    width_s: 2.0,
                },
            ],
        )
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let s = signal();
        let h = 1e-4;
        for i in 0..200 {
            let t = 7.0 + i as f64 * 0.03;
            let fd = (s.value(t + h) - s.value(t - h)) / (2.0 * h);
            assert!((fd - s.rate(t)).abs() < 1e-6, "rate at {t}");
            let fd2 = (s.rate(t + h) - s.rate(t - h)) / (2.0 * h);
            // Looser: at a blend's edge the third derivative jumps, and the central difference
            // picks up 15 delta h / w^3 = 3e-4 there.
            assert!((fd2 - s.accel(t)).abs() < 5e-4, "accel at {t}");
        }
    }

    #[test]
    fn integral_matches_quadrature_and_the_unblended_step() {
        let s = signal();
        // Composite Simpson on a fine grid.
        let (t_end, n) = (20.0, 20_000);
        let h = t_end / n as f64;
        let mut simpson = s.value(0.0) + s.value(t_end);
        for k in 1..n {
            let w = if k % 2 == 1 { 4.0 } else { 2.0 };
            simpson += w * s.value(k as f64 * h);
        }
        simpson *= h / 3.0;
        assert!((simpson - s.integral(t_end)).abs() < 1e-9);
        // After both blends: 2 t + 3 (t - 10) - 1.5 (t - 11), the unblended integral.
        let t = 15.0;
        let unblended = 2.0 * t + 3.0 * (t - 10.0) - 1.5 * (t - 11.0);
        assert!((s.integral(t) - unblended).abs() < 1e-12);
        assert_eq!(s.value(0.0), 2.0);
        assert!((s.value(30.0) - 3.5).abs() < 1e-15);
        assert_eq!(s.rate(30.0), 0.0);
    }
}
