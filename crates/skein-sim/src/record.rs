//! What the engine hands out while it runs, and the trait that receives it.

use nalgebra::Vector3;
pub use skein_formation::message::MessageKind;

/// One logged sample of one UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    pub t_s: f64,
    pub uav: u32,
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    /// Body rates p, q, r (NaN on the point-mass plant, which has no rotation).
    pub body_rates_radps: Vector3<f64>,
    /// Rotor speeds (NaN on the point-mass plant).
    pub rotor_speeds_radps: [f64; 4],
    pub accel_cmd_mps2: Vector3<f64>,
    pub roll_cmd_rad: f64,
    pub pitch_cmd_rad: f64,
    pub yaw_cmd_rad: f64,
    pub thrust_cmd_n: f64,
    /// Reference position of this UAV: leader position plus its offset.
    pub ref_position_m: Vector3<f64>,
    pub ref_velocity_mps: Vector3<f64>,
    /// Measured (noisy) position the controller saw.
    pub measured_position_m: Vector3<f64>,
    /// ‖p_i − p_0 − q_i‖ from the true state.
    pub formation_error_m: f64,
    /// Total wind (mean plus gust) acting on the UAV.
    pub wind_mps: Vector3<f64>,
    /// Energy used so far, all parts (J).
    pub energy_j: f64,
}

/// One transmission on the network.
#[derive(Debug, Clone, PartialEq)]
pub struct EventRow {
    pub t_s: f64,
    pub sender: u32,
    /// A trigger (held control updated) or a monitor message (continuous data for
    /// the event rule); its name is written where the event is serialised.
    pub kind: MessageKind,
    /// UAVs whose link delivers it (after its latency).
    pub receivers: Vec<u32>,
    /// UAVs whose link lost it.
    pub lost: Vec<u32>,
}

/// Receives the trajectory and the transmissions as the run goes. Implemented by
/// file writers at the edge.
pub trait Recorder {
    type Error;
    fn record(&mut self, row: &TrajectoryRow) -> Result<(), Self::Error>;
    /// A transmission; ignored unless the recorder cares.
    fn event(&mut self, _event: &EventRow) -> Result<(), Self::Error> {
        Ok(())
    }
    /// Whether [`Recorder::record`] keeps rows at all: `false` lets a run skip
    /// building them (their Euler angles; the metrics do not change).
    fn wants_rows(&self) -> bool {
        true
    }
}

/// Discards everything (benchmarks, validation runs).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullRecorder;

impl Recorder for NullRecorder {
    type Error = std::convert::Infallible;
    fn record(&mut self, _row: &TrajectoryRow) -> Result<(), Self::Error> {
        Ok(())
    }
    fn wants_rows(&self) -> bool {
        false
    }
}

/// Keeps every row and event in memory (tests, small studies).
#[derive(Debug, Default, Clone)]
pub struct MemoryRecorder {
    pub rows: Vec<TrajectoryRow>,
    pub events: Vec<EventRow>,
}

impl Recorder for MemoryRecorder {
    type Error = std::convert::Infallible;
    fn record(&mut self, row: &TrajectoryRow) -> Result<(), Self::Error> {
        self.rows.push(*row);
        Ok(())
    }

    fn event(&mut self, event: &EventRow) -> Result<(), Self::Error> {
        self.events.push(event.clone());
        Ok(())
    }
}

/// A recorder lent to a run: the run records into it, the owner keeps it.
impl<R: Recorder + ?Sized> Recorder for &mut R {
    type Error = R::Error;
    fn record(&mut self, row: &TrajectoryRow) -> Result<(), Self::Error> {
        (**self).record(row)
    }
    fn event(&mut self, event: &EventRow) -> Result<(), Self::Error> {
        (**self).event(event)
    }
    fn wants_rows(&self) -> bool {
        (**self).wants_rows()
    }
}

/// A recorder that may be absent (an output the run was not asked for).
impl<R: Recorder> Recorder for Option<R> {
    type Error = R::Error;
    fn record(&mut self, row: &TrajectoryRow) -> Result<(), Self::Error> {
        self.as_mut().map_or(Ok(()), |r| r.record(row))
    }
    fn event(&mut self, event: &EventRow) -> Result<(), Self::Error> {
        self.as_mut().map_or(Ok(()), |r| r.event(event))
    }
    fn wants_rows(&self) -> bool {
        self.as_ref().is_some_and(Recorder::wants_rows)
    }
}

/// Two recorders as one: every row and event goes to the first, then the second
/// (the CSV files and an MCAP log, say, or memory and the CSV files).
#[derive(Debug, Default, Clone)]
pub struct Tee<A, B>(pub A, pub B);

/// What stopped a [`Tee`]: the first recorder's error or the second's.
#[derive(Debug)]
pub enum TeeError<A, B> {
    First(A),
    Second(B),
}

impl<A: std::fmt::Display, B: std::fmt::Display> std::fmt::Display for TeeError<A, B> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TeeError::First(e) => e.fmt(f),
            TeeError::Second(e) => e.fmt(f),
        }
    }
}

impl<A, B> std::error::Error for TeeError<A, B>
where
    A: std::error::Error + 'static,
    B: std::error::Error + 'static,
{
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TeeError::First(e) => e.source(),
            TeeError::Second(e) => e.source(),
        }
    }
}

impl<A: Recorder, B: Recorder> Recorder for Tee<A, B> {
    type Error = TeeError<A::Error, B::Error>;
    fn record(&mut self, row: &TrajectoryRow) -> Result<(), Self::Error> {
        self.0.record(row).map_err(TeeError::First)?;
        self.1.record(row).map_err(TeeError::Second)
    }
    fn event(&mut self, event: &EventRow) -> Result<(), Self::Error> {
        self.0.event(event).map_err(TeeError::First)?;
        self.1.event(event).map_err(TeeError::Second)
    }
    fn wants_rows(&self) -> bool {
        self.0.wants_rows() || self.1.wants_rows()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t_s: f64) -> TrajectoryRow {
        let z = Vector3::zeros();
        TrajectoryRow {
            t_s,
            uav: 1,
            position_m: z,
            velocity_mps: z,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: 0.0,
            body_rates_radps: z,
            rotor_speeds_radps: [0.0; 4],
            accel_cmd_mps2: z,
            roll_cmd_rad: 0.0,
            pitch_cmd_rad: 0.0,
            yaw_cmd_rad: 0.0,
            thrust_cmd_n: 0.0,
            ref_position_m: z,
            ref_velocity_mps: z,
            measured_position_m: z,
            formation_error_m: 0.0,
            wind_mps: z,
            energy_j: 0.0,
        }
    }

    /// Refuses every row after the first `accept`.
    struct Full {
        accept: usize,
    }

    impl Recorder for Full {
        type Error = std::fmt::Error;
        fn record(&mut self, _row: &TrajectoryRow) -> Result<(), Self::Error> {
            if self.accept == 0 {
                return Err(std::fmt::Error);
            }
            self.accept -= 1;
            Ok(())
        }
    }

    #[test]
    fn a_tee_gives_both_recorders_everything_in_order() {
        let (mut a, mut b) = (MemoryRecorder::default(), MemoryRecorder::default());
        let mut tee = Tee(&mut a, Some(&mut b));
        let event = EventRow {
            t_s: 0.5,
            sender: 2,
            kind: MessageKind::Trigger,
            receivers: vec![1],
            lost: vec![],
        };
        for t in [0.0, 1.0] {
            tee.record(&row(t)).unwrap();
        }
        tee.event(&event).unwrap();
        assert_eq!(a.rows, b.rows);
        assert_eq!(a.rows.len(), 2);
        assert_eq!(a.events, vec![event.clone()]);
        assert_eq!(b.events, vec![event]);
    }

    #[test]
    fn a_tee_says_which_recorder_failed_and_an_absent_one_takes_anything() {
        let mut none: Option<Full> = None;
        assert!(none.record(&row(0.0)).is_ok());
        let mut tee = Tee(MemoryRecorder::default(), Full { accept: 1 });
        assert!(tee.record(&row(0.0)).is_ok());
        assert!(matches!(tee.record(&row(1.0)), Err(TeeError::Second(_))));
        // The first recorder had the row before the second refused it.
        assert_eq!(tee.0.rows.len(), 2);
        let mut tee = Tee(Full { accept: 0 }, MemoryRecorder::default());
        assert!(matches!(tee.record(&row(0.0)), Err(TeeError::First(_))));
        assert!(tee.1.rows.is_empty());
    }

    #[test]
    fn rows_are_wanted_unless_every_recorder_discards_them() {
        assert!(!NullRecorder.wants_rows());
        fn lent<R: Recorder>(r: R) -> bool {
            r.wants_rows()
        }
        assert!(!lent(&mut NullRecorder));
        assert!(lent(&mut MemoryRecorder::default()));
        assert!(!None::<MemoryRecorder>.wants_rows());
        assert!(Some(MemoryRecorder::default()).wants_rows());
        assert!(!Tee(NullRecorder, NullRecorder).wants_rows());
        assert!(Tee(NullRecorder, MemoryRecorder::default()).wants_rows());
        assert!(Tee(Full { accept: 0 }, NullRecorder).wants_rows());
    }
}
