//! Sensor timing: a measurement that reaches the controller some steps after it
//! was taken.

use nalgebra::Vector3;
use std::collections::VecDeque;

/// A fixed delay of whole control steps on a vector measurement. Until the line
/// has filled, the oldest sample taken is returned (a sensor that has just
/// started reports its first reading).
#[derive(Debug, Clone, PartialEq)]
pub struct DelayLine {
    steps: usize,
    samples: VecDeque<Vector3<f64>>,
}

impl DelayLine {
    /// A delay of `latency_s` at control step `dt_s`, rounded to whole steps.
    pub fn new(latency_s: f64, dt_s: f64) -> Self {
        let steps = if latency_s > 0.0 && dt_s > 0.0 {
            (latency_s / dt_s).round() as usize
        } else {
            0
        };
        Self {
            steps,
            samples: VecDeque::with_capacity(steps + 1),
        }
    }

    /// The delay in steps.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Takes the sample of now and returns the one `steps` ago.
    pub fn push(&mut self, now: Vector3<f64>) -> Vector3<f64> {
        if self.steps == 0 {
            return now;
        }
        if self.samples.len() > self.steps {
            self.samples.pop_front();
        }
        self.samples.push_back(now);
        self.samples[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_comes_out_after_the_delay() {
        let mut d = DelayLine::new(0.003, 0.001);
        assert_eq!(d.steps(), 3);
        let out: Vec<f64> = (0..8)
            .map(|k| d.push(Vector3::new(k as f64, 0.0, 0.0)).x)
            .collect();
        assert_eq!(out, [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn no_latency_is_a_pass_through() {
        let mut d = DelayLine::new(0.0, 0.001);
        assert_eq!(
            d.push(Vector3::new(1.0, 2.0, 3.0)),
            Vector3::new(1.0, 2.0, 3.0)
        );
    }
}
