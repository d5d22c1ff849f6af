//! Monte Carlo batches: the same scenario (same world) flown with independent sensor noise per
//! run seed, in parallel with rayon, and the batch statistics that judge a filter's
//! consistency: the average NEES over the runs at each filter step (ANEES) against its 95 %
//! chi-square interval (Bar-Shalom, Li & Kirubarajan, ch. 5.4), and the error figures across
//! runs.

use rayon::prelude::*;

use crate::closed_loop::{run, FilterClass, Run};
use crate::integrity_score::TrackRates;
use crate::metrics::chi_square_interval;
use crate::{Scenario, SensorProfile, SimError};

/// Degrees of freedom of a run's NEES (east, north position and velocity).
pub const NEES_DOF: usize = 4;

/// A finished batch: every run in seed order and the statistics over them.
#[derive(Clone, Debug)]
pub struct Batch {
    /// Seeds of the runs, in order.
    pub seeds: Vec<u64>,
    /// The runs, in seed order (deterministic whatever the thread count).
    pub runs: Vec<Run>,
    /// Statistics per filter step.
    pub epochs: Vec<EpochFigures>,
    /// Filter steps before this time (s) are left out of the consistency verdict (the
    /// alignment transient).
    pub settle_s: f64,
}

/// The batch at one filter step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpochFigures {
    /// Time (s).
    pub time_s: f64,
    /// Distance flown (m; the same in every run: one trajectory).
    pub distance_m: f64,
    /// RMS horizontal error over the runs (m).
    pub rms_error_m: f64,
    /// RMS of the filter's horizontal sigma over the runs (m).
    pub rms_sigma_m: f64,
    /// Average NEES over the runs that have one (ANEES); `None` if none has.
    pub anees: Option<f64>,
    /// Number of runs behind `anees`.
    pub nees_runs: usize,
}

/// The batch's consistency verdict.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Consistency {
    /// Time average of the ANEES over the judged steps.
    pub mean_anees: f64,
    /// The 95 % interval of one step's ANEES for this many runs:
    /// `[chi2(0.025; M n) / M, chi2(0.975; M n) / M]`.
    pub bounds: (f64, f64),
    /// Share of judged steps whose ANEES lies inside `bounds` (about 0.95 when consistent;
    /// the steps are correlated in time, so it scatters more than a binomial share).
    pub share_inside: f64,
    /// Number of judged steps.
    pub steps: usize,
}

impl Consistency {
    /// Whether the time-averaged ANEES lies inside the per-step 95 % interval.
    pub fn passes(&self) -> bool {
        self.mean_anees >= self.bounds.0 && self.mean_anees <= self.bounds.1
    }
}

/// Flies `runs` runs of `scenario` with seeds `first_seed..first_seed + runs` in parallel,
/// calling `progress` after each finished run.
pub fn run_batch(
    class: FilterClass,
    scenario: &Scenario,
    profile: &SensorProfile,
    runs: usize,
    first_seed: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<Batch, SimError> {
    if runs == 0 {
        return Err(SimError::Metrics(
            "a Monte Carlo batch needs at least one run (give --runs 1 or more)".into(),
        ));
    }
    let seeds: Vec<u64> = (0..runs as u64).map(|i| first_seed + i).collect();
    let results: Vec<Result<Run, SimError>> = seeds
        .par_iter()
        .map(|&seed| {
            let r = run(class, scenario, profile, seed);
            progress();
            r
        })
        .collect();
    let runs = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    let epochs = epoch_figures(&runs);
    Ok(Batch {
        seeds,
        runs,
        epochs,
        settle_s: 0.0,
    })
}

fn epoch_figures(runs: &[Run]) -> Vec<EpochFigures> {
    let steps = runs.iter().map(|r| r.samples.len()).min().unwrap_or(0);
    (0..steps)
        .map(|k| {
            let (mut e2, mut s2, mut nees, mut n) = (0.0, 0.0, 0.0, 0usize);
            for r in runs {
                let s = &r.samples[k];
                e2 += s.error_en_m.0 * s.error_en_m.0 + s.error_en_m.1 * s.error_en_m.1;
                s2 += s.sigma_h_m * s.sigma_h_m;
                if let Some(v) = s.nees {
                    nees += v;
                    n += 1;
                }
            }
            let m = runs.len() as f64;
            let first = &runs[0].samples[k];
            EpochFigures {
                time_s: first.time_s,
                distance_m: first.distance_m,
                rms_error_m: (e2 / m).sqrt(),
                rms_sigma_m: (s2 / m).sqrt(),
                anees: (n > 0).then(|| nees / n as f64),
                nees_runs: n,
            }
        })
        .collect()
}

impl Batch {
    /// Leave the steps before `settle_s` out of the consistency verdict.
    pub fn with_settle_time(mut self, settle_s: f64) -> Self {
        self.settle_s = settle_s;
        self
    }

    /// The consistency verdict over the steps after the settle time; `None` when no step has
    /// a NEES in every run.
    pub fn consistency(&self) -> Result<Option<Consistency>, SimError> {
        let m = self.runs.len();
        let judged: Vec<f64> = self
            .epochs
            .iter()
            .filter(|e| e.time_s >= self.settle_s && e.nees_runs == m)
            .filter_map(|e| e.anees)
            .collect();
        if judged.is_empty() {
            return Ok(None);
        }
        let (lo, hi) = chi_square_interval((m * NEES_DOF) as f64, 0.95)?;
        let bounds = (lo / m as f64, hi / m as f64);
        let inside = judged
            .iter()
            .filter(|&&a| a >= bounds.0 && a <= bounds.1)
            .count();
        Ok(Some(Consistency {
            mean_anees: judged.iter().sum::<f64>() / judged.len() as f64,
            bounds,
            share_inside: inside as f64 / judged.len() as f64,
            steps: judged.len(),
        }))
    }

    /// Moving-object screen figures summed over the runs.
    pub fn track_rates(&self) -> TrackRates {
        self.runs.iter().fold(TrackRates::default(), |mut t, r| {
            t.add(&r.integrity.track_rates());
            t
        })
    }

    /// A summary table of the batch.
    pub fn summary(&self) -> Result<String, SimError> {
        use std::fmt::Write as _;
        let mut t = String::new();
        let finals: Vec<f64> = self.runs.iter().map(Run::final_error_m).collect();
        let m = finals.len() as f64;
        let rms = (finals.iter().map(|e| e * e).sum::<f64>() / m).sqrt();
        let max = finals.iter().fold(0.0f64, |a, &b| a.max(b));
        let _ = writeln!(t, "{:<38} {:>14}", "figure (over the runs)", "value");
        let _ = writeln!(t, "{:<38} {:>14}", "runs (seeds)", {
            let (a, b) = (self.seeds[0], self.seeds[self.seeds.len() - 1]);
            format!("{} ({a}..={b})", self.runs.len())
        });
        if let Some(last) = self.epochs.last() {
            let _ = writeln!(t, "{:<38} {:>14.1}", "duration (s)", last.time_s);
            let _ = writeln!(t, "{:<38} {:>14.0}", "distance flown (m)", last.distance_m);
        }
        let _ = writeln!(t, "{:<38} {:>14.2}", "final horizontal error RMS (m)", rms);
        let _ = writeln!(t, "{:<38} {:>14.2}", "final horizontal error max (m)", max);
        let inside = self
            .runs
            .iter()
            .filter(|r| {
                r.samples.last().is_some_and(|s| {
                    libm::hypot(s.error_en_m.0, s.error_en_m.1) < 3.0 * s.sigma_h_m
                })
            })
            .count();
        let _ = writeln!(
            t,
            "{:<38} {:>14}",
            "runs ending inside 3 sigma",
            format!("{inside} / {}", self.runs.len())
        );
        // The runs ending outside, with the vertical gyro bias the simulation drew for them
        // (it sets the heading drift of a GNSS-denied flight): a consistent filter leaves at
        // most about 0.3 % of runs outside 3 sigma (0.27 % if its error were all along one axis).
        let outside: Vec<String> = self
            .seeds
            .iter()
            .zip(&self.runs)
            .filter_map(|(seed, r)| {
                let s = r.samples.last()?;
                let ratio = libm::hypot(s.error_en_m.0, s.error_en_m.1) / s.sigma_h_m;
                (ratio >= 3.0 || ratio.is_nan()).then(|| {
                    format!(
                        "{seed} ({ratio:.2} sigma; z gyro bias {:+.1} sigma)",
                        r.gyro_bias_draw_sigmas[2]
                    )
                })
            })
            .take(5)
            .collect();
        for (k, line) in outside.iter().enumerate() {
            let label = if k == 0 { "  outside: seed" } else { "" };
            let _ = writeln!(t, "{label:<30} {line:>22}");
        }
        for km in [10.0, 100.0] {
            let d = km * 1000.0;
            if let Some(k) = self.epochs.iter().position(|e| e.distance_m >= d) {
                let e = &self.epochs[k];
                let _ = writeln!(
                    t,
                    "{:<38} {:>14.3}",
                    format!("RMS error at {km:.0} km (% of distance)"),
                    100.0 * e.rms_error_m / e.distance_m
                );
            }
        }
        match self.consistency()? {
            Some(c) => {
                let _ = writeln!(
                    t,
                    "{:<38} {:>14}",
                    format!("ANEES ({NEES_DOF} dof, after {:.0} s)", self.settle_s),
                    format!("{:.2}", c.mean_anees)
                );
                let _ = writeln!(
                    t,
                    "{:<38} {:>14}",
                    "  95 % interval",
                    format!("[{:.2}, {:.2}]", c.bounds.0, c.bounds.1)
                );
                let _ = writeln!(
                    t,
                    "{:<38} {:>14}",
                    "  steps inside / verdict",
                    format!(
                        "{:.0} % / {}",
                        100.0 * c.share_inside,
                        if c.passes() { "pass" } else { "FAIL" }
                    )
                );
            }
            None => {
                let _ = writeln!(t, "{:<38} {:>14}", "ANEES", "undefined");
            }
        }
        let sum = |f: fn(&Run) -> usize| self.runs.iter().map(f).sum::<usize>();
        let spoofed = sum(|r| r.integrity.spoofed_detectable);
        if spoofed > 0 {
            let refused = sum(|r| r.integrity.spoofed_detectable_refused);
            let detected = self
                .runs
                .iter()
                .filter(|r| r.integrity.first_spoof_refusal_s.is_some())
                .count();
            let _ = writeln!(
                t,
                "{:<38} {:>14}",
                "runs detecting the spoofing",
                format!("{detected} / {}", self.runs.len())
            );
            let _ = writeln!(
                t,
                "{:<38} {:>14}",
                format!(
                    "spoofed (> {:.0} m) refused",
                    crate::integrity_score::SPOOF_DETECTABLE_M
                ),
                format!("{:.1} %", 100.0 * refused as f64 / spoofed as f64)
            );
        }
        let healthy = sum(|r| r.integrity.healthy);
        if healthy > 0 {
            let excluded = sum(|r| r.integrity.healthy_excluded);
            let gated = sum(|r| r.integrity.healthy_rejected);
            let _ = writeln!(
                t,
                "{:<38} {:>14}",
                "healthy excluded / gated",
                format!(
                    "{:.2} % / {:.2} %",
                    100.0 * excluded as f64 / healthy as f64,
                    100.0 * gated as f64 / healthy as f64
                )
            );
        }
        let tr = self.track_rates();
        if let (Some(d), Some(f)) = (tr.detection_rate(), tr.false_alarm_rate()) {
            let _ = writeln!(
                t,
                "{:<38} {:>14}",
                "moving tracks banned / static banned",
                format!("{:.1} % / {:.1} %", 100.0 * d, 100.0 * f)
            );
        }
        if let (Some(d), Some(f)) = (tr.slotted_detection_rate(), tr.slotted_false_alarm_rate()) {
            let _ = writeln!(
                t,
                "{:<38} {:>14}",
                "  of the tracks given a filter slot",
                format!("{:.1} % / {:.1} %", 100.0 * d, 100.0 * f)
            );
        }
        Ok(t)
    }

    /// The per-step statistics as CSV.
    pub fn csv(&self) -> Result<String, SimError> {
        use std::fmt::Write as _;
        let m = self.runs.len();
        let (lo, hi) = chi_square_interval((m * NEES_DOF) as f64, 0.95)?;
        let mut t = String::from(
            "time_s,distance_m,rms_error_m,rms_sigma_m,anees,anees_lo95,anees_hi95,nees_runs\n",
        );
        for e in &self.epochs {
            let anees = e.anees.map_or(String::new(), |a| format!("{a:.4}"));
            let _ = writeln!(
                t,
                "{:.2},{:.1},{:.4},{:.4},{},{:.4},{:.4},{}",
                e.time_s,
                e.distance_m,
                e.rms_error_m,
                e.rms_sigma_m,
                anees,
                lo / m as f64,
                hi / m as f64,
                e.nees_runs
            );
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::Sample;
    use crate::random::{normal, stream, Purpose};

    fn sample(k: usize, error_m: f64, nees: Option<f64>) -> Sample {
        Sample {
            time_s: 0.1 * k as f64,
            distance_m: 4.0 * k as f64,
            truth_en_m: (0.0, 0.0),
            error_en_m: (error_m, 0.0),
            velocity_error_en_mps: (0.0, 0.0),
            sigma_h_m: 1.0,
            sigma_en_m: (1.0, 0.0),
            nees,
            gnss: true,
            slots_in_use: 0,
        }
    }

    /// Runs whose NEES are independent chi-square(4) draws, scaled by `scale`.
    fn runs(m: usize, steps: usize, scale: f64, seed: u64) -> Vec<Run> {
        let mut rng = stream(seed, Purpose::Gnss);
        (0..m)
            .map(|_| Run {
                samples: (0..steps)
                    .map(|k| {
                        let nees: f64 = (0..NEES_DOF).map(|_| normal(&mut rng).powi(2)).sum();
                        sample(k, 1.0, Some(scale * nees))
                    })
                    .collect(),
                ..Run::default()
            })
            .collect()
    }

    fn batch(runs: Vec<Run>) -> Batch {
        Batch {
            seeds: (0..runs.len() as u64).collect(),
            epochs: epoch_figures(&runs),
            runs,
            settle_s: 0.0,
        }
    }

    #[test]
    fn consistent_batches_pass_and_overconfident_ones_fail() {
        let good = batch(runs(50, 400, 1.0, 1)).consistency().unwrap().unwrap();
        assert!(good.passes(), "{good:?}");
        assert!((good.share_inside - 0.95).abs() < 0.04, "{good:?}");
        assert!((good.mean_anees - 4.0).abs() < 0.1, "{good:?}");
        // 50 runs x 4 dof: the published chi-square(200) quantiles 162.73 and 241.06 / 50.
        assert!((good.bounds.0 - 3.2546).abs() < 2e-3, "{:?}", good.bounds);
        assert!((good.bounds.1 - 4.8212).abs() < 2e-3, "{:?}", good.bounds);
        // Covariance half the true one: NEES doubles.
        let over = batch(runs(50, 400, 2.0, 2)).consistency().unwrap().unwrap();
        assert!(!over.passes() && over.share_inside < 0.05, "{over:?}");
        // Too cautious (covariance twice the truth): also refused.
        let under = batch(runs(50, 400, 0.5, 3)).consistency().unwrap().unwrap();
        assert!(!under.passes(), "{under:?}");
    }

    /// Runs ending at 1 sigma are inside; one at 3.5 sigma is counted outside and named with
    /// its seed and gyro draw.
    #[test]
    fn runs_ending_outside_3_sigma_are_named() {
        let mut r = runs(3, 2, 1.0, 5);
        r[1].samples[1] = sample(1, 3.5, Some(12.25));
        r[1].gyro_bias_draw_sigmas = [0.0, 0.0, -2.5];
        let text = batch(r).summary().unwrap();
        assert!(text.contains("2 / 3"), "{text}");
        assert!(
            text.contains("outside: seed")
                && text.contains("1 (3.50 sigma; z gyro bias -2.5 sigma)"),
            "{text}"
        );
    }

    #[test]
    fn epoch_figures_by_hand_and_settle_time() {
        let mut a = runs(2, 3, 1.0, 4);
        a[0].samples[1] = sample(1, 3.0, Some(2.0));
        a[1].samples[1] = sample(1, 4.0, None);
        let b = batch(a).with_settle_time(0.05);
        let e = &b.epochs[1];
        assert!((e.rms_error_m - (12.5f64).sqrt()).abs() < 1e-12);
        assert_eq!((e.anees, e.nees_runs), (Some(2.0), 1));
        // Step 0 is before the settle time and step 1 lacks a NEES in one run: only step 2 counts.
        let c = b.consistency().unwrap().unwrap();
        assert_eq!(c.steps, 1);
        assert!(b.summary().unwrap().contains("runs (seeds)"));
        assert_eq!(b.csv().unwrap().lines().count(), 4);
        let demo = Scenario::load(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/tactical-demo.ron"),
        )
        .unwrap();
        let zero_runs = run_batch(
            FilterClass::Tactical,
            &demo,
            &SensorProfile::perfect(),
            0,
            1,
            &|| {},
        );
        assert!(zero_runs.is_err());
    }
}
