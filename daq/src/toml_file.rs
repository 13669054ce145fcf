//! Reading the project's TOML files (configuration, calibration, plan): a
//! regular file of bounded size, and a parse error said in one line.

/// Reads a text file of at most `limit` bytes, refusing anything but a
/// regular file (a FIFO, a device such as /dev/zero, a directory) by name
/// before it is opened, and never blocking on one put in its place
/// meanwhile ([`drivers::textfile::read`]).
pub use drivers::textfile::read as read_text_file;

/// One line from a TOML error: `line L, column C: KEY: message (in
/// [table])`, the key (or the table header) the error is at named, the
/// deserializer's type names said plainly. Every TOML file of the project
/// (configuration, calibration, plan) reports its errors this way.
pub fn describe_toml_error(text: &str, error: &toml::de::Error) -> String {
    let message = plain_types(error.message().trim());
    let Some(span) = error.span() else {
        return message;
    };
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
    let here = text[line_start..line_end].trim();
    let line = text[..start].matches('\n').count() + 1;
    let column = start - line_start + 1;
    let at = format!("line {line}, column {column}");
    if here.starts_with('[') {
        // The error is the table's own (a duplicate, a missing field).
        return format!("{at}: {here}: {message}");
    }
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|t| format!(" (in {t})"))
        .unwrap_or_default();
    match here.split_once('=').map(|(key, _)| key.trim()) {
        Some(key) if !key.is_empty() && !message.contains(&format!("`{key}`")) => {
            format!("{at}: {key}: {message}{table}")
        }
        _ => format!("{at}: {message}{table}"),
    }
}

/// The deserializer's Rust type names as a user reads them.
fn plain_types(message: &str) -> String {
    let mut plain = message.to_owned();
    for (rust, said) in [
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected usize", "expected a whole number from 0"),
        ("expected u64", "expected a whole number from 0"),
        ("expected u32", "expected a whole number from 0"),
        ("expected u16", "expected a whole number from 0 to 65535"),
        ("expected u8", "expected a whole number from 0 to 255"),
        ("expected i64", "expected a whole number"),
        ("expected i32", "expected a whole number"),
    ] {
        plain = plain.replace(rust, said);
    }
    if let Some(at) = plain.find("expected struct ") {
        plain.replace_range(at.., "expected a table");
    }
    plain
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_of<T: serde::de::DeserializeOwned + std::fmt::Debug>(text: &str) -> String {
        describe_toml_error(text, &toml::from_str::<T>(text).unwrap_err())
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        rate_hz: f64,
        count: u32,
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Outer {
        #[serde(rename = "loop")]
        loop_: Inner,
        #[serde(default)]
        driver: Option<Inner>,
    }

    #[test]
    fn the_key_and_its_table_are_named_and_types_said_plainly() {
        let e = error_of::<Outer>("loop = 5\n");
        assert_eq!(
            e,
            "line 1, column 8: loop: invalid type: integer `5`, expected a table"
        );
        let e = error_of::<Outer>("[loop]\nrate_hz = \"fast\"\ncount = 1\n");
        assert_eq!(
            e,
            "line 2, column 11: rate_hz: invalid type: string \"fast\", expected a number (in [loop])"
        );
        let e = error_of::<Outer>("[loop]\nrate_hz = 1.0\ncount = -1\n");
        assert!(
            e.contains(
                "count: invalid value: integer `-1`, expected a whole number from 0 (in [loop])"
            ),
            "{e}"
        );
    }

    #[test]
    fn an_error_of_a_table_names_that_table_not_the_one_before() {
        let e = error_of::<Outer>("[loop]\nrate_hz = 1.0\ncount = 1\n[driver]\nrate_hz = 2.0\n");
        assert!(
            e.starts_with("line 4, column 1: [driver]: missing field `count`"),
            "{e}"
        );
        let e = error_of::<Outer>("[loop]\nrate_hz = 1.0\ncount = 1\n[loop]\n");
        assert!(
            e.starts_with("line 4, column 2: [loop]: duplicate key"),
            "{e}"
        );
    }
}
