//! What the identification takes from a record: the configuration the
//! daemon ran with, and each stretch of excited ticks (flag `EXCITED`) as
//! the voltage applied and the angle read, checked whole: no lost tick, no
//! skipped deadline, every value a number, long enough.

use daq::Config;
use daq::ipc::{TickState, flags};
use daq::record::Recording;

/// The least excited time a fit is made from, s: 250 bits of the default
/// sequence, and 20 segments of the output-error fit.
pub const MIN_EXCITED_S: f64 = 5.0;

/// Why a record cannot be identified from; each names what it lacks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DataError {
    /// No tick state in the record.
    #[error(
        "no tick on rig/state: the record lacks the daemon's state channel (record with daqd --record or daq-log record)"
    )]
    NoStates,
    /// No `daqd` metadata with the configuration.
    #[error(
        "no `daqd` metadata record with the configuration the daemon ran with (its loop rate, encoder and the [model] to start from): record with daqd --record or daq-log record"
    )]
    NoConfig,
    /// The configuration in the metadata is refused.
    #[error("the configuration in its `daqd` metadata is refused: {0}")]
    BadConfig(String),
    /// No tick carries the excitation flag.
    #[error(
        "no excited tick (TickState flag 256, EXCITED): a record of the rig balancing alone does not determine Eq. 12; record a run with `daqctl excite start` or [excitation] at_start = true (docs/identification.md)"
    )]
    NoExcitation,
    /// Ticks lost beside or inside the excitation.
    #[error(
        "a gap in the record at the excited ticks: seq {after} is followed by seq {next} ({} ticks missing); the angle cannot be simulated through ticks whose voltage is unknown (record in lockstep, or with daq-log on an idle machine)", next - after - 1
    )]
    Gap {
        /// The last tick before the gap.
        after: u64,
        /// The first tick after it.
        next: u64,
    },
    /// A deadline skipped inside the excitation: the voltage was held longer.
    #[error(
        "a skipped deadline inside the excited ticks at seq {seq}: the loop's tick {from} is followed by tick {to}, so its voltage was held {} periods instead of one", to - from
    )]
    Skipped {
        /// The tick after which the deadline was skipped.
        seq: u64,
        /// Its executor tick index.
        from: u64,
        /// The next one's.
        to: u64,
    },
    /// A value that is not a number.
    #[error("tick seq {seq}: {field} is not a finite number")]
    NotFinite {
        /// The tick.
        seq: u64,
        /// The field.
        field: &'static str,
    },
    /// Too few excited ticks.
    #[error(
        "too short: {ticks} usable excited ticks ({seconds:.2} s), at least {min_s} s are needed (raise [excitation] duration_s)"
    )]
    TooShort {
        /// Excited ticks in stretches long enough to use.
        ticks: usize,
        /// Their time, s.
        seconds: f64,
        /// The least, s.
        min_s: f64,
    },
}

/// One stretch of consecutive excited ticks.
#[derive(Debug, Clone, PartialEq)]
pub struct Stretch {
    /// Sequence number of its first tick.
    pub first_seq: u64,
    /// The angle, rad, at each tick's reading, moved to the middle of its
    /// encoder count (a quadrature count is the floor of the angle).
    pub q: Vec<f64>,
    /// The voltage applied from each tick to the next, V.
    pub v: Vec<f64>,
    /// The load cells' moment about the rig's axis on the ground,
    /// `p_xm` times the total force, N m (NaN where the measured ZMP is not
    /// valid).
    pub moment: Vec<f64>,
    /// The load cells' total force, N (NaN where not valid).
    pub weight: Vec<f64>,
}

/// What a record gives the fit.
#[derive(Debug, Clone)]
pub struct Excited {
    /// The configuration the daemon ran with.
    pub config: Config,
    /// The tick period, s.
    pub dt: f64,
    /// One encoder count, rad.
    pub count_rad: f64,
    /// The excited stretches, each at least the shortest asked for.
    pub stretches: Vec<Stretch>,
}

impl Excited {
    /// Excited ticks in all stretches.
    pub fn ticks(&self) -> usize {
        self.stretches.iter().map(|s| s.q.len()).sum()
    }
}

fn excited(t: &TickState) -> bool {
    t.flags & flags::EXCITED != 0 && t.flags & flags::OUTPUT_ENABLED != 0
}

/// The excited stretches of `recording`, each at least `min_stretch_s`
/// long (shorter ones cannot fill a segment of the fit and are left out).
pub fn excited_stretches(recording: &Recording, min_stretch_s: f64) -> Result<Excited, DataError> {
    let states = &recording.states;
    if states.is_empty() {
        return Err(DataError::NoStates);
    }
    let text = recording
        .metadata
        .get("config")
        .filter(|t| !t.trim().is_empty())
        .ok_or(DataError::NoConfig)?;
    let config = Config::from_toml_str(text).map_err(|e| DataError::BadConfig(e.to_string()))?;
    if !states.iter().any(excited) {
        return Err(DataError::NoExcitation);
    }
    let dt = config.loop_.period();
    let count_rad = std::f64::consts::TAU / f64::from(config.estimator.counts_per_rev);
    let mut stretches = Vec::new();
    let mut current: Option<Stretch> = None;
    for (i, t) in states.iter().enumerate() {
        let next = states.get(i + 1);
        if let Some(n) = next
            && n.seq != t.seq + 1
            && (excited(t) || excited(n))
        {
            return Err(DataError::Gap {
                after: t.seq,
                next: n.seq,
            });
        }
        if !excited(t) {
            stretches.extend(current.take());
            continue;
        }
        for (field, value) in [("q", t.q), ("v_applied", t.v_applied)] {
            if !value.is_finite() {
                return Err(DataError::NotFinite { seq: t.seq, field });
            }
        }
        if let Some(n) = next.filter(|n| excited(n))
            && n.tick != t.tick + 1
        {
            return Err(DataError::Skipped {
                seq: t.seq,
                from: t.tick,
                to: n.tick,
            });
        }
        let s = current.get_or_insert_with(|| Stretch {
            first_seq: t.seq,
            q: Vec::new(),
            v: Vec::new(),
            moment: Vec::new(),
            weight: Vec::new(),
        });
        s.q.push(t.q + 0.5 * count_rad);
        s.v.push(t.v_applied);
        let weight: f64 = t.cell_force.iter().sum();
        let valid =
            t.flags & flags::ZMP_MEASURED_VALID != 0 && t.pxm.is_finite() && weight.is_finite();
        s.moment.push(if valid { t.pxm * weight } else { f64::NAN });
        s.weight.push(if valid { weight } else { f64::NAN });
    }
    stretches.extend(current);
    let min_ticks = (min_stretch_s / dt).round() as usize;
    stretches.retain(|s| s.q.len() >= min_ticks);
    let data = Excited {
        config,
        dt,
        count_rad,
        stretches,
    };
    let ticks = data.ticks();
    if (ticks as f64) * dt < MIN_EXCITED_S {
        return Err(DataError::TooShort {
            ticks,
            seconds: ticks as f64 * dt,
            min_s: MIN_EXCITED_S,
        });
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(n: u64, excited_from: u64) -> Recording {
        let mut r = Recording::default();
        r.metadata
            .insert("config".into(), Config::default().to_toml());
        r.states = (1..=n)
            .map(|seq| TickState {
                seq,
                tick: seq - 1,
                q: 1e-3 * (seq as f64 * 0.01).sin(),
                v_applied: 1.0,
                flags: flags::OUTPUT_ENABLED
                    | if seq >= excited_from {
                        flags::EXCITED
                    } else {
                        0
                    },
                ..TickState::default()
            })
            .collect();
        r
    }

    fn refusal(r: &Recording) -> String {
        excited_stretches(r, 0.25).unwrap_err().to_string()
    }

    #[test]
    fn a_whole_excited_stretch_is_taken_at_the_middle_of_its_counts() {
        let data = excited_stretches(&record(8000, 1001), 0.25).unwrap();
        assert_eq!(data.stretches.len(), 1);
        let s = &data.stretches[0];
        assert_eq!((s.first_seq, s.q.len()), (1001, 7000));
        let half = 0.5 * std::f64::consts::TAU / 4000.0;
        assert!((s.q[0] - (1e-3 * 10.01f64.sin() + half)).abs() < 1e-15);
    }

    #[test]
    fn missing_channels_gaps_skips_non_numbers_and_short_runs_are_refused_by_name() {
        assert!(refusal(&Recording::default()).starts_with("no tick on rig/state"));
        let mut r = record(8000, 1001);
        r.metadata.clear();
        assert!(refusal(&r).starts_with("no `daqd` metadata record"));
        let mut r = record(8000, 1001);
        r.metadata
            .insert("config".into(), "[model]\nra = -1\n".into());
        assert!(
            refusal(&r).starts_with(
                "the configuration in its `daqd` metadata is refused: model.ra: expected"
            ),
            "{}",
            refusal(&r)
        );
        assert!(refusal(&record(8000, 9000)).starts_with("no excited tick (TickState flag 256"));
        let mut r = record(8000, 1001);
        r.states.remove(4000);
        assert_eq!(
            refusal(&r),
            "a gap in the record at the excited ticks: seq 4000 is followed by seq 4002 (1 ticks missing); the angle cannot be simulated through ticks whose voltage is unknown (record in lockstep, or with daq-log on an idle machine)"
        );
        let mut r = record(8000, 1001);
        for t in &mut r.states[5000..] {
            t.tick += 3;
        }
        assert!(
            refusal(&r).starts_with(
                "a skipped deadline inside the excited ticks at seq 5000: the loop's tick 4999 is followed by tick 5003"
            ),
            "{}",
            refusal(&r)
        );
        let mut r = record(8000, 1001);
        r.states[3000].v_applied = f64::NAN;
        assert_eq!(
            refusal(&r),
            "tick seq 3001: v_applied is not a finite number"
        );
        assert_eq!(
            refusal(&record(8000, 4001)),
            "too short: 4000 usable excited ticks (4.00 s), at least 5 s are needed (raise [excitation] duration_s)"
        );
    }
}
