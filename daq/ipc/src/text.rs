//! The daemon's events in words, with how much they matter: what
//! `daqctl events` prints beside each event and what `daq-foxglove` puts in
//! its Foxglove Log channel.

use super::{Event, command_kind, event_kind, stop_code};
use daq_core::supervisor::{State, fault};

/// How much an event matters to whoever watches the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// Something the operator asked for, or a normal change.
    Info,
    /// The run ended.
    Warning,
    /// A fault latched, or the daemon's recorder failed.
    Error,
}

/// The name of a command kind, as `daqctl` spells the command.
pub fn command_name(kind: u32) -> String {
    match kind {
        command_kind::ARM => "arm",
        command_kind::DISARM => "disarm",
        command_kind::CLEAR_FAULT => "clear-fault",
        command_kind::ZERO_ENCODER => "zero-encoder",
        command_kind::SET_CONTROLLER => "controller",
        command_kind::SET_COMPENSATION => "compensation",
        command_kind::SET_GAINS => "gains",
        command_kind::START_SCENARIO => "scenario",
        command_kind::LOAD_CALIBRATION => "load-calibration",
        command_kind::PLACE_MASS => "place-mass",
        command_kind::CLEAR_MASSES => "clear-masses",
        command_kind::RIG_ON_PLATE => "rig-on-plate",
        command_kind::STAND_UP => "stand-up",
        command_kind::EXCITE => "excite",
        other => return format!("command {other}"),
    }
    .to_owned()
}

/// An event in one line ("state: balancing", "FAULT: angle limit
/// latched", "command applied: arm", ...) and how much it matters.
pub fn describe(e: &Event) -> (Severity, String) {
    match e.kind {
        event_kind::STATE => {
            let state = State::from_code(e.code);
            let name = state.map_or_else(|| format!("state {}", e.code), |s| s.as_str().to_owned());
            let severity = if state == Some(State::Fault) {
                Severity::Error
            } else {
                Severity::Info
            };
            (severity, format!("state: {name}"))
        }
        event_kind::FAULT if e.code == 0 => (
            Severity::Info,
            format!(
                "faults cleared (latched now: {})",
                fault::describe(e.faults)
            ),
        ),
        event_kind::FAULT => (
            Severity::Error,
            format!(
                "FAULT: {} latched (latched now: {})",
                fault::describe(e.code),
                fault::describe(e.faults)
            ),
        ),
        event_kind::COMMAND => (
            Severity::Info,
            format!("command applied: {}", command_name(e.code)),
        ),
        event_kind::STOP => (
            Severity::Warning,
            match e.code {
                stop_code::SIGNAL => "daemon stopped: by signal".to_owned(),
                stop_code::DURATION => "daemon stopped: end of its duration".to_owned(),
                stop_code::ERROR => "daemon stopped: its loop failed".to_owned(),
                other => format!("daemon stopped ({other})"),
            },
        ),
        event_kind::RECORDER => (
            Severity::Error,
            format!("the daemon's recorder failed (os error {})", e.code),
        ),
        other => (Severity::Info, format!("event of kind {other}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(kind: u32, code: u32, faults: u32) -> Event {
        Event {
            kind,
            code,
            faults,
            ..Event::default()
        }
    }

    #[test]
    fn faults_are_errors_and_name_their_bits_and_commands_their_names() {
        let (severity, text) = describe(&event(event_kind::FAULT, fault::ANGLE, fault::ANGLE));
        assert_eq!(severity, Severity::Error);
        assert!(
            text.starts_with("FAULT: ") && text.contains("angle"),
            "{text}"
        );
        let (severity, text) = describe(&event(event_kind::COMMAND, command_kind::ARM, 0));
        assert_eq!(
            (severity, text.as_str()),
            (Severity::Info, "command applied: arm")
        );
        let (severity, text) = describe(&event(event_kind::STATE, State::Fault as u32, 1));
        assert_eq!((severity, text.as_str()), (Severity::Error, "state: FAULT"));
        let (severity, _) = describe(&event(event_kind::STOP, stop_code::SIGNAL, 0));
        assert_eq!(severity, Severity::Warning);
    }

    #[test]
    fn every_command_kind_has_its_name() {
        // Kinds 1 to 14 (docs/ipc.md); `excite` was "command 14".
        for kind in 1..=command_kind::EXCITE {
            let name = command_name(kind);
            assert!(!name.starts_with("command "), "kind {kind}: {name}");
        }
        assert_eq!(command_name(command_kind::EXCITE), "excite");
        assert_eq!(command_name(99), "command 99");
    }
}
