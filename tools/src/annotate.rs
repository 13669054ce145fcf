//! What a figure says about its record besides the ticks: a title from the
//! record's `daqd` metadata (controller, compensation, disturbance, start
//! time) and marks on the time axis from its `rig/events` channel (state
//! changes, faults with their cause, commands that changed the run, the
//! stop), so that a fall is explained in the figure.

use std::collections::BTreeMap;
use std::path::Path;

use daq::Config;
use daq::config::DriverConfig;
use daq_core::supervisor::TripCause;
use daq_core::supervisor::{State, SupervisorConfig, fault};
use daq_ipc::TripCauseInHealth;
use daq_ipc::{Event, Health, TickState, command_kind, event_kind, flags, stop_code};
use drivers::mock::DisturbanceConfig;
use drivers::mock::FaultConfig;

/// A figure's title: what the record is, and a line of how it was run.
#[derive(Debug, Clone, PartialEq)]
pub struct Title {
    /// The experiment's name, or the file's.
    pub main: String,
    /// Controller, compensation, rig and disturbance, start time, daemon
    /// version; `None` when the record has no metadata.
    pub detail: Option<String>,
}

/// What kind of happening a mark is (its colour in the figure).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkKind {
    /// The supervisor's state changed.
    State,
    /// A fault latched or was cleared, or the recorder failed.
    Fault,
    /// An operator command changed the run.
    Command,
    /// The loop ended.
    Stop,
}

/// One vertical line on the time axis with its label.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    /// Time since the record's first tick, s.
    pub t_s: f64,
    /// A short label ("FAULT: timing fault", "armed").
    pub label: String,
    /// What happened.
    pub kind: MarkKind,
}

/// The record's configuration as written in its metadata, read without
/// checking it against this machine (a profile file named in it need not
/// exist here): `None` without one, the reason when it does not parse.
fn recorded_config(metadata: &BTreeMap<String, String>) -> Option<Result<Config, String>> {
    let text = metadata.get("config")?;
    Some(toml::from_str::<Config>(text).map_err(|e| e.message().to_owned()))
}

fn seconds(v: f64) -> String {
    if v.is_finite() {
        format!("{v} s")
    } else {
        "the end".to_owned()
    }
}

/// The disturbance scenario in a few words.
fn disturbance(d: &DisturbanceConfig) -> String {
    match d {
        DisturbanceConfig::None => "no disturbance".to_owned(),
        DisturbanceConfig::Step {
            start_s,
            torque_nm,
            end_s,
        } => format!(
            "step {torque_nm} N m from {} to {}",
            seconds(*start_s),
            seconds(*end_s)
        ),
        DisturbanceConfig::Impulse {
            start_s,
            duration_s,
            peak_torque_nm,
        } => format!("impulse {peak_torque_nm} N m peak at {start_s} s for {duration_s} s"),
        DisturbanceConfig::Profile { file } => format!("torque profile {}", file.display()),
        DisturbanceConfig::E1 => "E1 load".to_owned(),
        DisturbanceConfig::E2 => "E2 load".to_owned(),
        DisturbanceConfig::E3 => "E3 strike".to_owned(),
    }
}

/// The fault scenario by its configuration name, if there is one.
fn fault_scenario(f: &FaultConfig) -> Option<String> {
    if *f == FaultConfig::None {
        return None;
    }
    let value = toml::Value::try_from(f).ok()?;
    let kind = value.get("kind")?.as_str()?.replace('_', " ");
    Some(format!("fault scenario: {kind}"))
}

/// How a run was set up, from its configuration: "operational
/// controller, compensation on, simulated rig, E3 strike".
pub fn setup(c: &Config) -> String {
    let mut parts = vec![
        format!("{} controller", c.control.mode.as_str()),
        format!(
            "compensation {}",
            if c.control.compensation { "on" } else { "off" }
        ),
    ];
    match &c.driver {
        DriverConfig::Mock => {
            parts.push(format!(
                "simulated rig, {}",
                disturbance(&c.mock.disturbance)
            ));
            parts.extend(fault_scenario(&c.mock.fault));
        }
        DriverConfig::Serial(s) => parts.push(format!("DAQ board on {}", s.port.display())),
    }
    parts.join(", ")
}

/// The title of a record's figure: the experiment's name (or the file's)
/// and, when the record has metadata, how it was run and when.
pub fn title(metadata: &BTreeMap<String, String>, file: &Path) -> Title {
    let main = metadata
        .get("experiment")
        .cloned()
        .unwrap_or_else(|| file.display().to_string());
    if metadata.is_empty() {
        return Title { main, detail: None };
    }
    let mut parts = Vec::new();
    match recorded_config(metadata) {
        Some(Ok(c)) => parts.push(setup(&c)),
        Some(Err(e)) => parts.push(format!("configuration unreadable ({e})")),
        None => parts.push("no configuration recorded".to_owned()),
    }
    if let Some(start) = metadata.get("wall_clock_start") {
        parts.push(format!("started {start}"));
    }
    if let Some(v) = metadata.get("daemon_version") {
        parts.push(format!("daqd {v}"));
    }
    Title {
        main,
        detail: Some(parts.join("; ")),
    }
}

/// The tick of sequence number `seq`, if the record holds it.
fn tick(states: &[TickState], seq: u64) -> Option<&TickState> {
    states
        .binary_search_by_key(&seq, |s| s.seq)
        .ok()
        .map(|i| &states[i])
}

/// A command's label, from the tick it took effect in; `None` for the
/// commands a state change or a fault mark already shows (arm, disarm,
/// clear-fault).
fn command_label(code: u32, after: Option<&TickState>) -> Option<String> {
    let on = |bit: u32| after.map(|s| s.flags & bit != 0);
    let label = match code {
        command_kind::ARM | command_kind::DISARM | command_kind::CLEAR_FAULT => return None,
        command_kind::ZERO_ENCODER => "encoder zeroed".to_owned(),
        command_kind::SET_CONTROLLER => match on(flags::OPERATIONAL) {
            Some(true) => "controller: operational".to_owned(),
            Some(false) => "controller: joint".to_owned(),
            None => "controller changed".to_owned(),
        },
        command_kind::SET_COMPENSATION => match on(flags::COMPENSATION) {
            Some(true) => "compensation on".to_owned(),
            Some(false) => "compensation off".to_owned(),
            None => "compensation changed".to_owned(),
        },
        command_kind::SET_GAINS => "gains set".to_owned(),
        command_kind::START_SCENARIO => "scenario started".to_owned(),
        command_kind::LOAD_CALIBRATION => "calibration loaded".to_owned(),
        command_kind::PLACE_MASS => "mass placed".to_owned(),
        command_kind::CLEAR_MASSES => "masses cleared".to_owned(),
        command_kind::RIG_ON_PLATE => "rig on plate changed".to_owned(),
        command_kind::STAND_UP => "stood up".to_owned(),
        other => format!("command {other}"),
    };
    Some(label)
}

fn stop_label(code: u32) -> String {
    match code {
        stop_code::SIGNAL => "stop: signal".to_owned(),
        stop_code::DURATION => "stop: end of duration".to_owned(),
        stop_code::ERROR => "stop: loop error".to_owned(),
        other => format!("stop ({other})"),
    }
}

/// The label and kind of one event, `None` for what another mark of the
/// same tick already says (the state change into FAULT beside the fault
/// that caused it) and for the commands that only arm or disarm.
fn label(e: &Event, events: &[Event], states: &[TickState]) -> Option<(String, MarkKind)> {
    match e.kind {
        event_kind::STATE => {
            let name = State::from_code(e.code)
                .map_or_else(|| format!("state {}", e.code), |s| s.as_str().to_owned());
            let faulted_here = events
                .iter()
                .any(|f| f.kind == event_kind::FAULT && f.tick_seq == e.tick_seq && f.code != 0);
            if e.code == State::Fault as u32 && faulted_here {
                None
            } else {
                Some((name, MarkKind::State))
            }
        }
        event_kind::FAULT if e.code == 0 => Some(("fault cleared".to_owned(), MarkKind::Fault)),
        event_kind::FAULT => Some((
            format!("FAULT: {}", fault::describe(e.code)),
            MarkKind::Fault,
        )),
        event_kind::COMMAND => {
            command_label(e.code, tick(states, e.tick_seq)).map(|l| (l, MarkKind::Command))
        }
        event_kind::STOP => Some((stop_label(e.code), MarkKind::Stop)),
        event_kind::RECORDER => Some((
            format!("RECORDING FAILED (os error {})", e.code),
            MarkKind::Fault,
        )),
        other => Some((format!("event {other}"), MarkKind::State)),
    }
}

/// Time of `time_ns` since `t0_ns`, s, when it lies within the record's
/// ticks (`t_end_s` is the last one's).
fn within(time_ns: u64, t0_ns: u64, t_end_s: f64) -> Option<f64> {
    let t = time_ns.checked_sub(t0_ns)? as f64 * 1e-9;
    (t <= t_end_s + 1e-9).then_some(t)
}

/// The marks of a record's events on its time axis (time 0 is its first
/// tick), in the events' order; events outside its ticks' span are left
/// out.
pub fn marks(states: &[TickState], events: &[Event]) -> Vec<Mark> {
    let (Some(first), Some(last)) = (states.first(), states.last()) else {
        return Vec::new();
    };
    let t_end = last.time_ns.saturating_sub(first.time_ns) as f64 * 1e-9;
    events
        .iter()
        .filter_map(|e| {
            let t_s = within(e.time_ns, first.time_ns, t_end)?;
            let (label, kind) = label(e, events, states)?;
            Some(Mark { t_s, label, kind })
        })
        .collect()
}

/// For each fault the record's events show latching, its cause with the
/// figures that tripped it, from the health report that carries it
/// (`Health::trip_*`), with the limits of the record's configuration:
/// "4.20 s: timing fault: 9 deadlines missed in a row, ...". A fault whose
/// cause no health report carries is named by its bits.
pub fn fault_causes(
    states: &[TickState],
    events: &[Event],
    health: &[Health],
    metadata: &BTreeMap<String, String>,
) -> Vec<String> {
    let Some(first) = states.first() else {
        return Vec::new();
    };
    let limits = match recorded_config(metadata) {
        Some(Ok(c)) => c.supervisor,
        _ => SupervisorConfig::default(),
    };
    events
        .iter()
        .filter(|e| e.kind == event_kind::FAULT && e.code != 0)
        .map(|e| {
            let t = e.time_ns.saturating_sub(first.time_ns) as f64 * 1e-9;
            let cause = health
                .iter()
                .find(|h| h.trip_bits != 0 && h.trip_tick_seq == e.tick_seq)
                .map_or_else(
                    || fault::describe(e.code),
                    |h| TripCause::from_health(h).explain(&limits),
                );
            format!("{t:.2} s: {cause}")
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(kind: u32, code: u32, tick_seq: u64) -> Event {
        Event {
            kind,
            code,
            tick_seq,
            time_ns: tick_seq * 1_000_000,
            ..Event::default()
        }
    }

    fn ticks(n: u64) -> Vec<TickState> {
        (1..=n)
            .map(|seq| TickState {
                seq,
                time_ns: seq * 1_000_000,
                flags: if seq > 500 { flags::OPERATIONAL } else { 0 },
                ..TickState::default()
            })
            .collect()
    }

    #[test]
    fn events_become_labelled_marks_at_their_times() {
        let states = ticks(1000);
        let events = [
            event(event_kind::COMMAND, command_kind::ARM, 1),
            event(event_kind::STATE, State::Armed as u32, 1),
            event(event_kind::STATE, State::Balancing as u32, 201),
            event(event_kind::COMMAND, command_kind::SET_CONTROLLER, 501),
            event(event_kind::STATE, State::Fault as u32, 801),
            event(event_kind::FAULT, fault::TIMING, 801),
            event(event_kind::STOP, stop_code::DURATION, 1000),
            event(event_kind::STATE, State::Disabled as u32, 2000),
        ];
        let got: Vec<(String, String)> = marks(&states, &events)
            .into_iter()
            .map(|m| (format!("{:.3}", m.t_s), m.label))
            .collect();
        let want = [
            ("0.000", "armed"),
            ("0.200", "balancing"),
            ("0.500", "controller: operational"),
            ("0.800", "FAULT: timing fault"),
            ("0.999", "stop: end of duration"),
        ];
        let want: Vec<(String, String)> = want
            .iter()
            .map(|(t, l)| ((*t).to_owned(), (*l).to_owned()))
            .collect();
        assert_eq!(got, want);
    }

    #[test]
    fn a_record_without_metadata_is_titled_by_its_file_alone() {
        let t = title(&BTreeMap::new(), Path::new("/tmp/run.mcap"));
        assert_eq!(t.main, "/tmp/run.mcap");
        assert_eq!(t.detail, None);
    }

    #[test]
    fn a_config_that_does_not_parse_is_said_in_the_title() {
        let metadata = BTreeMap::from([("config".to_owned(), "[control]\nmode = 3\n".to_owned())]);
        let t = title(&metadata, Path::new("run.mcap"));
        let detail = t.detail.unwrap();
        assert!(detail.starts_with("configuration unreadable ("), "{detail}");
    }
}
