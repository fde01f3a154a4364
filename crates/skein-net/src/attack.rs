//! Denial-of-service attack schedules (the paper's Eqs 11, 22–24 context): when the
//! network, or chosen links, carry nothing. Seeded and precomputed, so a schedule is
//! a pure function of time.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Errors in an attack definition.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AttackError {
    #[error("`{field}` = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("window {index} [{start}, {end}] is empty, reversed or overlaps the previous one")]
    BadWindow { index: usize, start: f64, end: f64 },
}

/// How attacks are scheduled.
#[derive(Debug, Clone, PartialEq)]
pub enum AttackModel {
    None,
    /// On for `duty · period` at the start of every period, from `start_s` to `end_s`.
    Periodic {
        period_s: f64,
        duty: f64,
        start_s: f64,
        end_s: f64,
    },
    /// Random windows within De Persis–Tesi bounds: attack starts in any [s, t] at most
    /// 1 + (t − s)/τ_D, attacked time at most κ + (t − s)/T, κ = the longest window.
    Random {
        tau_d_s: f64,
        t_ratio: f64,
        start_s: f64,
        end_s: f64,
        seed: u64,
    },
    /// Scripted windows [start, end].
    Windows(Vec<(f64, f64)>),
}

/// A precomputed attack schedule: sorted, disjoint windows.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AttackSchedule {
    windows: Vec<(f64, f64)>,
}

fn check(
    field: &'static str,
    value: f64,
    ok: bool,
    reason: &'static str,
) -> Result<(), AttackError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(AttackError::Invalid {
            field,
            value,
            reason,
        })
    }
}

/// `0 ≤ start_s ≤ end_s`.
fn check_span(start_s: f64, end_s: f64) -> Result<(), AttackError> {
    check("start_s", start_s, start_s >= 0.0, "must not be negative")?;
    check(
        "end_s",
        end_s,
        end_s >= start_s,
        "must not be before start_s",
    )
}

impl AttackSchedule {
    /// Expands a model into windows over [0, horizon_s].
    pub fn new(model: &AttackModel, horizon_s: f64) -> Result<Self, AttackError> {
        let mut windows = Vec::new();
        match model {
            AttackModel::None => {}
            AttackModel::Periodic {
                period_s,
                duty,
                start_s,
                end_s,
            } => {
                check("period_s", *period_s, *period_s > 0.0, "must be positive")?;
                check(
                    "duty",
                    *duty,
                    (0.0..=1.0).contains(duty),
                    "must lie in [0, 1]",
                )?;
                check_span(*start_s, *end_s)?;
                let end = end_s.min(horizon_s);
                let mut t = *start_s;
                while t < end && *duty > 0.0 {
                    windows.push((t, (t + duty * period_s).min(end)));
                    t += period_s;
                }
            }
            AttackModel::Random {
                tau_d_s,
                t_ratio,
                start_s,
                end_s,
                seed,
            } => {
                check("tau_d_s", *tau_d_s, *tau_d_s > 0.0, "must be positive")?;
                check(
                    "t_ratio",
                    *t_ratio,
                    *t_ratio > 1.0,
                    "must exceed 1 (attacked fraction 1/T < 1)",
                )?;
                check_span(*start_s, *end_s)?;
                let mut rng = ChaCha8Rng::seed_from_u64(*seed ^ 0x000a_77ac_4d05);
                let end = end_s.min(horizon_s);
                let mut t = *start_s;
                while t < end {
                    // Starts at least τ_D apart; each window at most 1/T of its spacing.
                    let spacing = tau_d_s * (1.0 + rng.random::<f64>() * 2.0);
                    let length = spacing / t_ratio * rng.random::<f64>();
                    windows.push((t, (t + length).min(end)));
                    t += spacing;
                }
            }
            AttackModel::Windows(list) => {
                let mut last_end = f64::NEG_INFINITY;
                for (index, &(start, end)) in list.iter().enumerate() {
                    if !(start.is_finite()
                        && end.is_finite()
                        && end > start
                        && start >= last_end
                        && start >= 0.0)
                    {
                        return Err(AttackError::BadWindow { index, start, end });
                    }
                    last_end = end;
                    windows.push((start, end));
                }
            }
        }
        windows.retain(|w| w.1 > w.0);
        Ok(Self { windows })
    }

    pub fn windows(&self) -> &[(f64, f64)] {
        &self.windows
    }

    /// Whether the network is denied at time `t_s` (windows are [start, end)).
    pub fn is_attacked(&self, t_s: f64) -> bool {
        let i = self.windows.partition_point(|w| w.0 <= t_s);
        i > 0 && t_s < self.windows[i - 1].1
    }

    /// Total attacked time in [0, t_s].
    pub fn attacked_time_s(&self, t_s: f64) -> f64 {
        self.windows
            .iter()
            .map(|&(a, b)| (b.min(t_s) - a).max(0.0))
            .sum()
    }

    /// End of the last window (None without attacks).
    pub fn last_end_s(&self) -> Option<f64> {
        self.windows.last().map(|w| w.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_windows_follow_the_duty() {
        let s = AttackSchedule::new(
            &AttackModel::Periodic {
                period_s: 2.0,
                duty: 0.5,
                start_s: 5.0,
                end_s: 60.0,
            },
            100.0,
        )
        .unwrap();
        assert!(
            !s.is_attacked(4.99)
                && s.is_attacked(5.0)
                && s.is_attacked(5.99)
                && !s.is_attacked(6.0)
        );
        assert!(s.is_attacked(7.5) && !s.is_attacked(60.5));
        // Windows start at 5, 7, …, 59: 28 of 1 s each.
        assert!((s.attacked_time_s(100.0) - 28.0).abs() < 1e-9);
        assert_eq!(s.last_end_s(), Some(60.0));
    }

    #[test]
    fn random_windows_respect_the_de_persis_tesi_bounds() {
        let (tau_d, t_ratio) = (1.5, 2.5);
        let model = AttackModel::Random {
            tau_d_s: tau_d,
            t_ratio,
            start_s: 0.0,
            end_s: 500.0,
            seed: 3,
        };
        let s = AttackSchedule::new(&model, 500.0).unwrap();
        let w = s.windows();
        assert!(w.len() > 50);
        let kappa = w.iter().map(|x| x.1 - x.0).fold(0.0, f64::max);
        for (i, a) in w.iter().enumerate() {
            for b in &w[i..] {
                let (lo, hi) = (a.0, b.1);
                let starts = w.iter().filter(|x| x.0 >= lo && x.0 <= hi).count() as f64;
                assert!(starts <= 1.0 + (hi - lo) / tau_d + 1e-9);
                let attacked: f64 = w.iter().map(|x| (x.1.min(hi) - x.0.max(lo)).max(0.0)).sum();
                assert!(attacked <= kappa + (hi - lo) / t_ratio + 1e-9);
            }
        }
        assert_eq!(s, AttackSchedule::new(&model, 500.0).unwrap());
    }

    #[test]
    fn bad_definitions_are_named() {
        assert!(AttackSchedule::new(
            &AttackModel::Periodic {
                period_s: 2.0,
                duty: 1.5,
                start_s: 0.0,
                end_s: 1.0
            },
            10.0
        )
        .is_err());
        assert!(matches!(
            AttackSchedule::new(&AttackModel::Windows(vec![(1.0, 2.0), (1.5, 3.0)]), 10.0),
            Err(AttackError::BadWindow { index: 1, .. })
        ));
    }
}
