//! The vocabulary every section's validation speaks: a refusal that names its
//! key and what was expected, and the one way numbers are shown in it.
//!
//! ```
//! use daq_core::check::{ConfigError, readable};
//!
//! let e = ConfigError::range("loop.rate_hz", false, "a rate from 10 to 20000 Hz", 5.0).unwrap_err();
//! assert_eq!(e.to_string(), "loop.rate_hz: expected a rate from 10 to 20000 Hz, got 5");
//! assert_eq!(readable(1e300), "1e300");
//! ```

/// A configuration value that was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A key's value is outside its range.
    #[error("{key}: expected {expected}")]
    Invalid {
        /// The dotted key, e.g. `observer.k1z`.
        key: String,
        /// What the key accepts.
        expected: String,
    },
    /// The text is not valid TOML for this configuration.
    #[error("{0}")]
    Syntax(String),
}

impl ConfigError {
    /// `Ok` when `ok`, else an [`ConfigError::Invalid`] for `key`.
    pub fn require(key: &str, ok: bool, expected: &str) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(ConfigError::Invalid {
                key: key.to_owned(),
                expected: expected.to_owned(),
            })
        }
    }

    /// `Ok` when `ok`, else an [`ConfigError::Invalid`] for `key` that says
    /// what was expected and what was given (`got` printed readably).
    pub fn range(key: &str, ok: bool, expected: &str, got: impl Given) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(ConfigError::Invalid {
                key: key.to_owned(),
                expected: format!("{expected}, got {}", got.shown()),
            })
        }
    }
}

/// A value as a refusal shows it: a whole number as it is, a real one
/// [`readable`].
pub trait Given {
    /// The value's text.
    fn shown(&self) -> String;
}

impl Given for f64 {
    fn shown(&self) -> String {
        readable(*self)
    }
}

impl Given for &str {
    fn shown(&self) -> String {
        format!("{self:?}")
    }
}

macro_rules! given_whole {
    ($($t:ty),*) => {
        $(impl Given for $t {
            fn shown(&self) -> String {
                self.to_string()
            }
        })*
    };
}

given_whole!(u8, u16, u32, u64, usize, i32);

/// A number as a person reads it (`0.005`, `1e300`, `2.5e-7`, not three
/// hundred digits): the one formatting every refusal uses, configuration
/// and command alike.
pub fn readable(value: f64) -> String {
    let magnitude = value.abs();
    if value != 0.0 && value.is_finite() && !(1e-4..1e6).contains(&magnitude) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

/// `x` rounded to `digits` significant figures (at least 1), so that a
/// derived limit prints as it is checked: `significant(0.02066 / 100.0, 4)`
/// is the number written `0.0002066`.
pub fn significant(x: f64, digits: usize) -> f64 {
    format!("{x:.*e}", digits.max(1) - 1).parse().unwrap_or(x)
}
