//! What the identification takes from a record: the configuration the
//! daemon ran with, and each stretch of excited ticks (flag `EXCITED`) as
//! the voltage applied and the angle read, every value a number, split at
//! each skipped deadline or gap (a segment of the fit never spans one), long
//! enough; when too little is left, why (the excitation ended early by a
//! fault, a disarm or its stop, or the breaks left too little).

use daq::Config;
use daq_ipc::{TickState, flags};
use daq_record::Recording;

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
        "no `daqd` metadata record with the configuration the daemon ran with (its loop rate, encoder and the [model] to start from): record with daqd --record or daq-log record; for a recovered copy of a damaged record, name the configuration it was taken with (daq-ident --config FILE)"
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
    /// The ticks' own period is not the configuration's loop period (a
    /// `--config` of another run).
    #[error(
        "the record's ticks come {ticks_ms:.3} ms apart, but its configuration's loop runs at {configured_hz} Hz: the configuration is not the one the record was taken with"
    )]
    RateMismatch {
        /// The median period of consecutive ticks' deadlines, ms.
        ticks_ms: f64,
        /// `[loop] rate_hz`.
        configured_hz: f64,
    },
    /// A value that is not a number.
    #[error("tick seq {seq}: {field} is not a finite number")]
    NotFinite {
        /// The tick.
        seq: u64,
        /// The field.
        field: &'static str,
    },
    /// Too few usable excited ticks; `why` says why (the excitation ended
    /// early, or skipped deadlines and gaps left too little between them),
    /// and what to change.
    #[error(
        "too short: {ticks} usable excited ticks ({seconds:.2} s), at least {min_s} s are needed: {why}"
    )]
    TooShort {
        /// Excited ticks in stretches long enough to use.
        ticks: usize,
        /// Their time, s.
        seconds: f64,
        /// The least, s.
        min_s: f64,
        /// Why, and what to change.
        why: String,
    },
}

/// Where the excited ticks break: a segment of the fit never spans one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Break {
    /// A deadline skipped after tick `seq`: the loop's tick `from` is
    /// followed by tick `to`, so its voltage was held `to - from` periods.
    Skipped {
        /// The tick after which the deadline was skipped.
        seq: u64,
        /// Its executor tick index.
        from: u64,
        /// The next one's.
        to: u64,
    },
    /// Ticks missing from the record: `after` is followed by `next`.
    Gap {
        /// The last tick before the gap.
        after: u64,
        /// The first tick after it.
        next: u64,
    },
}

impl Break {
    /// The record's tick (seq) the break follows.
    pub fn seq(&self) -> u64 {
        match *self {
            Break::Skipped { seq, .. } => seq,
            Break::Gap { after, .. } => after,
        }
    }
}

/// An excitation that ended before its configured duration, and why (the
/// record's events say it).
#[derive(Debug, Clone, PartialEq)]
pub struct EarlyEnd {
    /// The last excited tick (seq).
    pub last_seq: u64,
    /// How long it ran, s, of its configured duration.
    pub ran_s: f64,
    /// Its configured duration, s.
    pub duration_s: f64,
    /// What ended it, in words ("a fault: angle limit", "a disarm", ...).
    pub cause: String,
    /// What to change.
    pub advice: String,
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
    /// The excited stretches, each at least the shortest asked for; none
    /// spans a skipped deadline or a gap.
    pub stretches: Vec<Stretch>,
    /// The skipped deadlines and gaps at or inside the excited ticks.
    pub breaks: Vec<Break>,
    /// Segments of the fit left out for a skipped deadline or a gap inside:
    /// a stretch beside a break shorter than a segment, or the part segment
    /// at the break of a longer one.
    pub left_out_segments: usize,
    /// The first excitation that ended before its duration, if any.
    pub early_end: Option<EarlyEnd>,
}

impl Excited {
    /// Excited ticks in all stretches.
    pub fn ticks(&self) -> usize {
        self.stretches.iter().map(|s| s.q.len()).sum()
    }

    /// What was left out for skipped deadlines and gaps, in words (`None`
    /// when nothing was): "N segments left out: a skipped deadline or a gap
    /// inside (S skipped deadlines, G gaps; the first after seq X)".
    pub fn left_out(&self) -> Option<String> {
        let first = self.breaks.first()?;
        let skipped = self
            .breaks
            .iter()
            .filter(|b| matches!(b, Break::Skipped { .. }))
            .count();
        let gaps = self.breaks.len() - skipped;
        Some(format!(
            "{} segments left out: a skipped deadline or a gap inside ({skipped} skipped deadlines, {gaps} gaps; the first after seq {})",
            self.left_out_segments,
            first.seq()
        ))
    }
}

/// The median period of consecutive ticks (seq one apart), by their
/// deadlines (time less wake-up latency), s; `None` with fewer than two.
fn tick_period(states: &[TickState]) -> Option<f64> {
    let mut periods: Vec<u64> = states
        .windows(2)
        .filter(|w| w[1].seq == w[0].seq + 1)
        .map(|w| w[1].deadline_ns().saturating_sub(w[0].deadline_ns()))
        .take(10_000)
        .collect();
    if periods.is_empty() {
        return None;
    }
    let middle = periods.len() / 2;
    let (_, median, _) = periods.select_nth_unstable(middle);
    Some(*median as f64 * 1e-9)
}

fn excited(t: &TickState) -> bool {
    t.flags & flags::EXCITED != 0 && t.flags & flags::OUTPUT_ENABLED != 0
}

/// The configuration a record carries, with its tick period, s; refused
/// when absent or unreadable, without an excited tick, or when the ticks'
/// rate is not the configured one.
fn checked_config(recording: &Recording) -> Result<(Config, f64), DataError> {
    let states = &recording.states;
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
    // Ticks without their times (all alike) say nothing of the rate.
    if let Some(ticks_dt) = tick_period(states).filter(|p| *p > 0.0)
        && (ticks_dt - dt).abs() > 0.01 * dt
    {
        return Err(DataError::RateMismatch {
            ticks_ms: ticks_dt * 1e3,
            configured_hz: config.loop_.rate_hz,
        });
    }
    Ok((config, dt))
}

/// Adds an excited tick's angle (mid-count), voltage and, where the
/// measured ZMP is valid, the cells' moment and weight to `s`.
fn push_tick(s: &mut Stretch, t: &TickState, count_rad: f64) {
    s.q.push(t.q + 0.5 * count_rad);
    s.v.push(t.v_applied);
    let weight: f64 = t.cell_force.iter().sum();
    let valid = t.flags & flags::ZMP_MEASURED_VALID != 0 && t.pxm.is_finite() && weight.is_finite();
    s.moment.push(if valid { t.pxm * weight } else { f64::NAN });
    s.weight.push(if valid { weight } else { f64::NAN });
}

/// The break after excited tick `t`, if `next` does not follow it: a gap
/// or a skipped deadline ends the stretch (the angle cannot be simulated
/// through ticks whose voltage is unknown, or held longer than a period).
/// `t` is the stretch's last (its voltage is applied after the stretch's
/// last angle, so it is never used).
fn break_after(t: &TickState, next: Option<&TickState>) -> Option<Break> {
    match next {
        Some(n) if n.seq != t.seq + 1 => Some(Break::Gap {
            after: t.seq,
            next: n.seq,
        }),
        Some(n) if excited(n) && n.tick != t.tick + 1 => Some(Break::Skipped {
            seq: t.seq,
            from: t.tick,
            to: n.tick,
        }),
        _ => None,
    }
}

/// The excited stretches of `recording`, each at least `min_stretch_s`
/// long (shorter ones cannot fill a segment of the fit and are left out).
pub fn excited_stretches(recording: &Recording, min_stretch_s: f64) -> Result<Excited, DataError> {
    let states = &recording.states;
    if states.is_empty() {
        return Err(DataError::NoStates);
    }
    let (config, dt) = checked_config(recording)?;
    let count_rad = std::f64::consts::TAU / f64::from(config.estimator.counts_per_rev);
    let mut stretches = Vec::new();
    let mut breaks = Vec::new();
    // Each stretch with whether a break comes before it and after it.
    let mut after_break = false;
    let mut current: Option<Stretch> = None;
    for (i, t) in states.iter().enumerate() {
        let next = states.get(i + 1);
        if !excited(t) {
            stretches.extend(current.take().map(|s| (s, after_break, false)));
            after_break = false;
            if let Some(n) = next
                && n.seq != t.seq + 1
                && excited(n)
            {
                breaks.push(Break::Gap {
                    after: t.seq,
                    next: n.seq,
                });
                after_break = true;
            }
            continue;
        }
        for (field, value) in [("q", t.q), ("v_applied", t.v_applied)] {
            if !value.is_finite() {
                return Err(DataError::NotFinite { seq: t.seq, field });
            }
        }
        let s = current.get_or_insert_with(|| Stretch {
            first_seq: t.seq,
            q: Vec::new(),
            v: Vec::new(),
            moment: Vec::new(),
            weight: Vec::new(),
        });
        push_tick(s, t, count_rad);
        if let Some(b) = break_after(t, next) {
            breaks.push(b);
            stretches.extend(current.take().map(|s| (s, after_break, true)));
            after_break = true;
        }
    }
    stretches.extend(current.map(|s| (s, after_break, false)));
    let min_ticks = (min_stretch_s / dt).round() as usize;
    // A stretch beside a break leaves out a segment: the whole stretch
    // when it is shorter than one, else the part segment at its break.
    let left_out_segments = stretches
        .iter()
        .filter(|(s, after, before)| {
            (*after || *before)
                && (s.q.len() < min_ticks || (*before && s.q.len() % min_ticks.max(1) != 0))
        })
        .count();
    let stretches: Vec<Stretch> = stretches
        .into_iter()
        .map(|(s, _, _)| s)
        .filter(|s| s.q.len() >= min_ticks)
        .collect();
    let early_end = early_end(recording, &config, dt);
    let data = Excited {
        config,
        dt,
        count_rad,
        stretches,
        breaks,
        left_out_segments,
        early_end,
    };
    let ticks = data.ticks();
    if (ticks as f64) * dt < MIN_EXCITED_S {
        return Err(DataError::TooShort {
            ticks,
            seconds: ticks as f64 * dt,
            min_s: MIN_EXCITED_S,
            why: too_short_why(&data),
        });
    }
    Ok(data)
}

/// Why the usable excited ticks are too few, and what to change.
fn too_short_why(data: &Excited) -> String {
    let mut why = Vec::new();
    if let Some(e) = &data.early_end {
        why.push(format!(
            "the excitation ended after {:.2} s of its {} s (last excited tick seq {}) by {}; {}",
            e.ran_s, e.duration_s, e.last_seq, e.cause, e.advice
        ));
    }
    if let Some(left) = data.left_out() {
        why.push(format!(
            "{left}; record on an idle machine, with [loop] pacing = \"lockstep\" on the mock, or excite longer"
        ));
    }
    if why.is_empty() {
        why.push("raise [excitation] duration_s".to_owned());
    }
    why.join("; ")
}

/// The first run of excited ticks that ended before the configured
/// duration, and what ended it, from the record's events.
fn early_end(recording: &Recording, config: &Config, dt: f64) -> Option<EarlyEnd> {
    use daq_core::supervisor::fault;
    use daq_ipc::{command_kind, event_kind};
    let states = &recording.states;
    let duration_ticks = (config.excitation.duration_s / dt).round() as u64;
    let mut i = 0;
    while i < states.len() {
        if !excited(&states[i]) {
            i += 1;
            continue;
        }
        let first = states[i].seq;
        let mut j = i;
        while j + 1 < states.len() && excited(&states[j + 1]) {
            j += 1;
        }
        let last = states[j].seq;
        let ran = last - first + 1;
        i = j + 1;
        if ran >= duration_ticks {
            continue;
        }
        // What happened on the tick after the last excited one (or on it).
        let near = |e: &&daq_ipc::Event| e.tick_seq >= last && e.tick_seq <= last + 1;
        let events: Vec<_> = recording.events.iter().filter(near).collect();
        let excitation = &config.excitation;
        let smaller = format!(
            "a smaller [excitation] amplitude_v (now {} V) or shorter bits (bit_ticks, now {}) keep the body inside the limits",
            excitation.amplitude_v, excitation.bit_ticks
        );
        let (cause, advice) = if let Some(e) = events
            .iter()
            .find(|e| e.kind == event_kind::FAULT && e.code != 0)
        {
            (
                format!("a fault: {} latched", fault::describe(e.code)),
                smaller,
            )
        } else if events
            .iter()
            .any(|e| e.kind == event_kind::COMMAND && e.code == command_kind::DISARM)
        {
            (
                "a disarm".to_owned(),
                "excite again and leave the rig armed until it ends".to_owned(),
            )
        } else if events
            .iter()
            .any(|e| e.kind == event_kind::COMMAND && e.code == command_kind::EXCITE)
        {
            (
                "its stop (daqctl excite stop)".to_owned(),
                "let it run its duration".to_owned(),
            )
        } else if events.iter().any(|e| e.kind == event_kind::STOP) {
            (
                "the daemon's stop".to_owned(),
                "run the daemon longer than the excitation".to_owned(),
            )
        } else if j + 1 == states.len() {
            (
                "the end of the record".to_owned(),
                "record until the excitation ends".to_owned(),
            )
        } else {
            (
                "the output going off or the state leaving balancing (no event in the record says which)".to_owned(),
                "check the record's events (daq-log info)".to_owned(),
            )
        };
        return Some(EarlyEnd {
            last_seq: last,
            ran_s: ran as f64 * dt,
            duration_s: excitation.duration_s,
            cause,
            advice,
        });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(n: u64, excited_from: u64) -> Recording {
        let mut r = Recording::default();
        // The excitation's configured duration: all of its excited ticks.
        let mut config = Config::default();
        config.excitation.duration_s =
            (n + 1).saturating_sub(excited_from).max(2000) as f64 / 1000.0;
        r.metadata.insert("config".into(), config.to_toml());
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
        // Gaps and skipped deadlines that leave too little are refused,
        // saying so.
        let mut r = record(8000, 1001);
        for k in (1..35).rev() {
            r.states.remove(1000 + 200 * k);
        }
        assert_eq!(
            refusal(&r),
            "too short: 0 usable excited ticks (0.00 s), at least 5 s are needed: 35 segments left out: a skipped deadline or a gap inside (0 skipped deadlines, 34 gaps; the first after seq 1200); record on an idle machine, with [loop] pacing = \"lockstep\" on the mock, or excite longer"
        );
        let mut r = record(8000, 1001);
        for (k, t) in r.states.iter_mut().enumerate() {
            t.tick += (k as u64).saturating_sub(1000) / 200;
        }
        assert!(
            refusal(&r).starts_with(
                "too short: 0 usable excited ticks (0.00 s), at least 5 s are needed: 35 segments left out: a skipped deadline or a gap inside (34 skipped deadlines, 0 gaps; the first after seq 1200)"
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
            "too short: 4000 usable excited ticks (4.00 s), at least 5 s are needed: raise [excitation] duration_s"
        );
    }

    #[test]
    fn a_skipped_deadline_or_a_gap_ends_a_stretch_not_the_record() {
        let mut r = record(8000, 1001);
        r.states.remove(4100);
        for t in &mut r.states[5000..] {
            t.tick += 3;
        }
        let data = excited_stretches(&r, 0.25).unwrap();
        assert_eq!(
            data.breaks,
            [
                Break::Gap {
                    after: 4100,
                    next: 4102
                },
                Break::Skipped {
                    seq: 5001,
                    from: 5000,
                    to: 5004
                }
            ]
        );
        let runs: Vec<(u64, usize)> = data
            .stretches
            .iter()
            .map(|s| (s.first_seq, s.q.len()))
            .collect();
        assert_eq!(runs, [(1001, 3100), (4102, 900), (5002, 2999)]);
        assert_eq!(
            data.left_out().unwrap(),
            "2 segments left out: a skipped deadline or a gap inside (1 skipped deadlines, 1 gaps; the first after seq 4100)"
        );
        assert_eq!(data.early_end, None);
        // Without a break, nothing is said.
        assert_eq!(
            excited_stretches(&record(8000, 1001), 0.25)
                .unwrap()
                .left_out(),
            None
        );
    }

    #[test]
    fn an_excitation_ended_by_a_fault_says_the_fault_not_the_duration() {
        use daq_core::supervisor::fault;
        use daq_ipc::{Event, event_kind};
        // 894 excited ticks of the 7 s, then the angle limit.
        let mut r = record(8000, 1001);
        for t in &mut r.states[1894..] {
            t.flags = 0;
        }
        r.events.push(Event {
            kind: event_kind::FAULT,
            tick_seq: 1895,
            code: fault::ANGLE,
            faults: fault::ANGLE,
            ..Event::default()
        });
        let e = refusal(&r);
        assert_eq!(
            e,
            "too short: 894 usable excited ticks (0.89 s), at least 5 s are needed: the excitation ended after 0.89 s of its 7 s (last excited tick seq 1894) by a fault: angle limit latched; a smaller [excitation] amplitude_v (now 3 V) or shorter bits (bit_ticks, now 20) keep the body inside the limits"
        );
        assert!(!e.contains("duration_s"));
        // A disarm, the excitation's stop, the daemon's stop, the record's
        // end: each named.
        use daq_ipc::{command_kind, stop_code};
        for (kind, code, cause) in [
            (
                event_kind::COMMAND,
                command_kind::DISARM,
                "by a disarm; excite again and leave the rig armed until it ends",
            ),
            (
                event_kind::COMMAND,
                command_kind::EXCITE,
                "by its stop (daqctl excite stop); let it run its duration",
            ),
            (
                event_kind::STOP,
                stop_code::SIGNAL,
                "by the daemon's stop; run the daemon longer than the excitation",
            ),
        ] {
            r.events = vec![Event {
                kind,
                tick_seq: 1895,
                code,
                ..Event::default()
            }];
            let e = refusal(&r);
            assert!(e.ends_with(cause), "{e}");
        }
        r.events.clear();
        r.states.truncate(1894);
        let e = refusal(&r);
        assert!(
            e.ends_with("by the end of the record; record until the excitation ends"),
            "{e}"
        );
    }
}
