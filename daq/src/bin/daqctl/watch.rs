//! `daqctl watch FIELD...`: chosen fields of the tick state, live, one line
//! each, redrawn in place on a terminal (a refresh's lines one after the
//! other when the output is not one).

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use daq_ipc::TickState;
use serde_json::Value;

use super::follow::{Follow, Message};

/// The tick state's field names, as its JSON (and the recorder's) names them.
pub fn field_names() -> Vec<String> {
    match serde_json::to_value(TickState::default()) {
        Ok(Value::Object(m)) => m.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

/// Refuses a field the tick state does not have, naming those it has.
pub fn check_fields(fields: &[String]) -> Result<(), String> {
    let known = field_names();
    match fields.iter().find(|f| !known.contains(f)) {
        Some(f) => Err(format!(
            "watch: the tick state has no field `{f}` (it has: {})",
            known.join(", ")
        )),
        None => Ok(()),
    }
}

fn show(value: &Value) -> String {
    match value {
        Value::Number(n) if n.is_f64() => n
            .as_f64()
            .map_or_else(|| n.to_string(), |v| format!("{v:+.6}")),
        Value::Array(items) => items.iter().map(show).collect::<Vec<_>>().join(" "),
        other => other.to_string(),
    }
}

/// The lines for `fields` of `state`.
pub fn lines(state: &TickState, fields: &[String]) -> Vec<String> {
    let value = serde_json::to_value(state).unwrap_or(Value::Null);
    let width = fields.iter().map(String::len).max().unwrap_or(0);
    fields
        .iter()
        .map(|f| format!("{f:<width$}  {}", show(&value[f.as_str()])))
        .collect()
}

/// Shows the newest tick's `fields` `rate_hz` times a second until the
/// duration is over.
pub fn watch(follow: &Follow, fields: &[String], rate_hz: f64) {
    let terminal = std::io::stdout().is_terminal();
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let mut drawn = false;
    let mut out = std::io::stdout().lock();
    while !follow.over() {
        let started = Instant::now();
        let newest = follow.pending().fold(None, |last, m| match m {
            Message::State(s) => Some(s),
            _ => last,
        });
        if let Some(state) = newest {
            if terminal && drawn {
                // Back up over the previous refresh and draw over it.
                let _ = write!(out, "\x1b[{}A", fields.len());
            }
            for line in lines(&state, fields) {
                let clear = if terminal { "\x1b[2K" } else { "" };
                let _ = writeln!(out, "{clear}{line}");
            }
            let _ = out.flush();
            drawn = true;
        }
        std::thread::sleep(period.saturating_sub(started.elapsed()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_the_states_json_names_and_a_wrong_one_is_named() {
        assert!(check_fields(&["q".into(), "seq".into(), "cell_force".into()]).is_ok());
        let e = check_fields(&["angle".into()]).unwrap_err();
        assert!(e.contains("`angle`") && e.contains("pxm"), "{e}");
        let s = TickState {
            seq: 7,
            q: 0.05,
            pxm: f64::NAN,
            ..TickState::default()
        };
        let shown = lines(&s, &["seq".into(), "q".into(), "pxm".into()]);
        assert_eq!(shown, ["seq  7", "q    +0.050000", "pxm  null"]);
    }
}
