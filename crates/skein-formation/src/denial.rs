//! Which estimate a UAV flies on while it is cut off (Eq 11's τ switches it in).

/// The estimator of Eqs 22–23 and its alternatives (switched in by Eq 11's τ).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DenialEstimator {
    /// Propagate only the missing data — neighbours' last δ̂ with e^{As} — keep the
    /// own estimate live and update the control every step (control notes' repair).
    Predictive,
    /// Eqs 22–23 as printed: ẑ' = A ẑ from the last z, U = η2 K2 ẑ (η2 = η1, K2 = K1).
    Paper,
    /// Keep the last held control.
    Hold,
    /// No feedback while denied (feed-forward and disturbance cancellation only).
    Zero,
}

impl DenialEstimator {
    pub fn name(self) -> &'static str {
        match self {
            DenialEstimator::Predictive => "predictive",
            DenialEstimator::Paper => "paper",
            DenialEstimator::Hold => "hold",
            DenialEstimator::Zero => "zero",
        }
    }
}
