//! Reading the project's TOML files (configuration, calibration, plan): a
//! regular file of bounded size, and a parse error said in one line.

/// Reads a text file of at most `limit` bytes, refusing anything but a
/// regular file (a FIFO, a device such as /dev/zero, a directory) by name
/// before it is opened, and never blocking on one put in its place
/// meanwhile ([`drivers::textfile::read`]).
pub use drivers::textfile::read as read_text_file;

/// One line from a TOML error: `line L, column C: message (in [table])`.
/// Every TOML file of the project (configuration, calibration, plan)
/// reports its errors this way.
pub fn describe_toml_error(text: &str, error: &toml::de::Error) -> String {
    let message = error.message().trim();
    let Some(span) = error.span() else {
        return message.to_owned();
    };
    let before = &text[..span.start.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    let table = before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|t| format!(" (in {t})"))
        .unwrap_or_default();
    format!("line {line}, column {column}: {message}{table}")
}
