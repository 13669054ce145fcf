//! The daemon's configuration: one TOML file for plant, nominal model,
//! gains, observer, filter, calibration and scenario, with the paper's
//! values as defaults. Unknown keys and out-of-range values are refused with
//! a message naming the key.
//!
//! ```
//! let config = daq::Config::from_toml_str("[control.joint]\nkp = 0.05\n").unwrap();
//! assert_eq!(config.control.joint.kp, 0.05);
//! let error = daq::Config::from_toml_str("[control.joint]\nkp = 1e300\n").unwrap_err();
//! assert_eq!(
//!     error.to_string(),
//!     "control.joint.kp: expected a gain within control.bounds.joint_kp = [0.005, 0.2] N m/rad \
//!      (a command could set no other), got 1e300"
//! );
//! ```
//!
//! Every number has a range with its unit and the reason for its ends (the
//! README's table); every path that starts the daemon or checks it
//! (`daqd`, `daqd --check`) reads the files through the same functions:
//! [`Config::load`] and [`Config::load_calibration`].

use std::path::{Path, PathBuf};

use drivers::mock::MockConfig;
use serde::{Deserialize, Serialize};

use daq_core::calibration::CellCalibration;
use daq_core::check::{ConfigError, readable};
use daq_core::control::ControlConfig;
use daq_core::estimator::EstimatorConfig;
use daq_core::excitation::ExcitationConfig;
use daq_core::model::NominalModel;
use daq_core::observer::ObserverConfig;
use daq_core::plant::{BLIND_DRIVE_MAX_S, ticks_within};
use daq_core::stack::StackConfig;
use daq_core::supervisor::SupervisorConfig;
use daq_ipc::IpcConfig;

use crate::calibration_file::{CalibrationError, CalibrationFile};

/// The largest configuration file read, bytes (1 MiB: the full
/// configuration printed by `--print-config` is under 5 KiB).
pub const CONFIG_FILE_MAX_BYTES: u64 = 1 << 20;

use crate::toml_file::{describe_toml_error, read_text_file};

/// The simulated rig's default tolerance of missed deadlines in a row, s
/// (`supervisor.timing_fault_ticks` when the file does not set it): half
/// the [`daq_core::supervisor::SIMULATED_TIMING_MAX_S`] it may be set to, well
/// beyond the 5-70 ms a desktop or VM kernel stalls a thread.
pub const SIMULATED_TIMING_DEFAULT_S: f64 = 0.5;

/// The excitation's default amplitude as a share of `control.v_max` (3 V
/// of the paper's 24 V; half the quarter it may be set to).
pub const EXCITATION_SHARE_DEFAULT: f64 = 0.125;

/// The largest stack the loop's thread may prefault, KiB: half the 2 MiB
/// stack Rust gives a thread (prefaulting 8 MiB overflowed it and aborted
/// daqd).
pub const PREFAULT_STACK_MAX_KIB: usize = 1024;

/// A configuration file that could not be used: names the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {error}", path.display())]
pub struct ConfigFileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong with it.
    pub error: ConfigFileProblem,
}

/// What is wrong with a configuration file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileProblem {
    /// It could not be read.
    #[error("cannot read: {0}")]
    Read(std::io::Error),
    /// Its content was refused.
    #[error(transparent)]
    Content(#[from] ConfigError),
}

/// How the loop is paced (`[loop] pacing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum PacingConfig {
    /// Absolute deadlines on CLOCK_MONOTONIC.
    Timer,
    /// The device's sample clock paces the loop.
    Device,
    /// Virtual time, as fast as possible.
    Lockstep,
}

impl PacingConfig {
    /// The executor's pacing.
    pub fn to_rt(self) -> rt_loop::Pacing {
        match self {
            PacingConfig::Timer => rt_loop::Pacing::Timer,
            PacingConfig::Device => rt_loop::Pacing::Device,
            PacingConfig::Lockstep => rt_loop::Pacing::Lockstep,
        }
    }
}

/// The loop's rate, pacing and real-time settings (`[loop]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// `timer`, `device` or `lockstep`.
    pub pacing: PacingConfig,
    /// Pin the loop's thread to this CPU (absent: no pinning).
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority, 1-99 (0: stay SCHED_OTHER).
    pub priority: u8,
    /// Lock all memory (mlockall).
    pub lock_memory: bool,
    /// Stack to pre-fault before the first tick, KiB.
    pub prefault_stack_kib: usize,
    /// Timer pacing: spin this long before each deadline, us.
    pub spin_us: u32,
    /// Refuse to run unless SCHED_FIFO, mlockall, pinning and the CPU
    /// latency QoS are granted.
    pub require_rt: bool,
    /// Hold the kernel's CPU latency QoS (`/dev/cpu_dma_latency`) at this
    /// many us while the loop runs, so that no CPU sleeps in an idle state
    /// slower to leave (0: the shallowest); -1: do not ask for it.
    pub cpu_dma_latency_us: i32,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            pacing: PacingConfig::Timer,
            cpu: None,
            priority: 80,
            lock_memory: true,
            prefault_stack_kib: 256,
            spin_us: 0,
            require_rt: false,
            cpu_dma_latency_us: 0,
        }
    }
}

impl LoopConfig {
    /// The tick period, s.
    pub fn period(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// The tick period, whole ns.
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// The CPU latency QoS to hold, us (`None`: not asked for, -1).
    pub fn cpu_dma_latency(&self) -> Option<u32> {
        u32::try_from(self.cpu_dma_latency_us).ok()
    }
}

/// Which rig the daemon drives (`[driver]`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DriverConfig {
    /// The simulated rig of `[mock]`.
    #[default]
    Mock,
    /// The USB DAQ board (or `daq-board-sim`) on a serial port.
    Serial(SerialDriverConfig),
}

/// The serial DAQ board's port and settings (`[driver] kind = "serial"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialDriverConfig {
    /// The port: `/dev/serial/by-id/usb-...` (stable across re-plugging),
    /// `/dev/daq-board` from the udev rule, or `daq-board-sim`'s link.
    pub port: PathBuf,
    /// Baud rate (USB CDC-ACM ignores it; a UART needs >= 460800).
    pub baud: u32,
    /// The H-bridge's supply, V: full-scale duty applies this.
    pub supply_v: f64,
    /// Board-side watchdog to ask for, ms: the board opens the bridge when
    /// no command came for this long.
    pub watchdog_ms: u16,
    /// How long to wait for the board's hello, ms.
    pub handshake_timeout_ms: u32,
    /// How often to try to reconnect after a disconnect, ms.
    pub reconnect_interval_ms: u32,
}

impl Default for SerialDriverConfig {
    fn default() -> Self {
        Self {
            port: PathBuf::from("/dev/daq-board"),
            baud: 921_600,
            supply_v: 24.0,
            watchdog_ms: 5,
            handshake_timeout_ms: 1000,
            reconnect_interval_ms: 200,
        }
    }
}

impl SerialDriverConfig {
    /// Checks the ranges for a loop at `rate_hz`.
    fn validate(&self, rate_hz: f64) -> Result<(), ConfigError> {
        ConfigError::require(
            "driver.port",
            !self.port.as_os_str().is_empty(),
            "the board's serial port, e.g. /dev/serial/by-id/usb-...",
        )?;
        ConfigError::range(
            "driver.baud",
            (9_600..=4_000_000).contains(&self.baud),
            "9600 to 4000000 baud (USB CDC-ACM ignores it; a UART needs >= 460800 at 1 kHz, and 4000000 is Linux's highest standard rate)",
            self.baud,
        )?;
        ConfigError::range(
            "driver.supply_v",
            self.supply_v.is_finite() && self.supply_v > 0.0 && self.supply_v <= 48.0,
            "a voltage above 0 and at most 48 V (the H-bridge's supply; the paper's motor is a 24 V one)",
            self.supply_v,
        )?;
        let blind_ms = BLIND_DRIVE_MAX_S * 1e3;
        ConfigError::range(
            "driver.watchdog_ms",
            (1..=blind_ms as u16).contains(&self.watchdog_ms),
            &format!(
                "1 to {blind_ms} ms (a daemon killed outright leaves the last voltage on this long: at the full 24 V the body turns 7 deg in 50 ms)"
            ),
            self.watchdog_ms,
        )?;
        let period_ms = 1e3 / rate_hz;
        ConfigError::range(
            "driver.watchdog_ms",
            f64::from(self.watchdog_ms) >= period_ms,
            &format!(
                "at least one tick, {} ms at loop.rate_hz = {} (shorter, the board opens the bridge between two commands)",
                readable(period_ms),
                readable(rate_hz)
            ),
            self.watchdog_ms,
        )?;
        ConfigError::range(
            "driver.handshake_timeout_ms",
            (10..=60_000).contains(&self.handshake_timeout_ms),
            "10 to 60000 ms (a board answers its hello within milliseconds; a start waits a minute at most)",
            self.handshake_timeout_ms,
        )?;
        ConfigError::range(
            "driver.reconnect_interval_ms",
            (10..=60_000).contains(&self.reconnect_interval_ms),
            "10 to 60000 ms (10 ms: no busy loop on a missing port; a board plugged back in is found within a minute)",
            self.reconnect_interval_ms,
        )
    }

    /// The driver's settings, for a loop at `rate_hz`.
    pub fn to_driver(&self, rate_hz: f64) -> drivers::serial::SerialConfig {
        drivers::serial::SerialConfig {
            port: self.port.clone(),
            baud: self.baud,
            supply_v: self.supply_v,
            watchdog_ms: self.watchdog_ms,
            rate_hz: rate_hz.round() as u32,
            handshake_timeout: std::time::Duration::from_millis(self.handshake_timeout_ms.into()),
            reconnect_interval: std::time::Duration::from_millis(self.reconnect_interval_ms.into()),
        }
    }
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Loop rate.
    #[serde(rename = "loop")]
    pub loop_: LoopConfig,
    /// The controller's nominal model.
    pub model: NominalModel,
    /// Controller choice, gains and voltage limit.
    pub control: ControlConfig,
    /// Disturbance observer gains.
    pub observer: ObserverConfig,
    /// Angle and rate estimation.
    pub estimator: EstimatorConfig,
    /// A calibration file written by `daq-calib` (absent: `[calibration]`
    /// is in force). Loaded at start; a malformed or implausible one stops
    /// the daemon with the reason.
    pub calibration_file: Option<PathBuf>,
    /// Load-cell calibration in force (when no file is named).
    pub calibration: CellCalibration,
    /// Safety supervisor limits.
    pub supervisor: SupervisorConfig,
    /// The identification excitation (command `excite`).
    pub excitation: ExcitationConfig,
    /// IPC services.
    pub ipc: IpcConfig,
    /// Which rig to drive.
    pub driver: DriverConfig,
    /// The simulated rig (truth and scenario).
    pub mock: MockConfig,
}

/// The configuration `daqd` runs without `--config` (mock rig, timer
/// pacing, joint controller with the observer, the E2 load, armed at start).
pub const DEFAULT_TOML: &str = include_str!("../config/daqd.toml");

impl Config {
    /// [`DEFAULT_TOML`], parsed.
    pub fn embedded_default() -> Result<Self, String> {
        Self::from_toml_str(DEFAULT_TOML).map_err(|e| format!("embedded default: {e}"))
    }

    /// [`Config::embedded_default`] with a command line's flags applied as
    /// [`Config::from_toml_str_with`] applies them: the defaults then
    /// follow the rig the flags choose.
    pub fn embedded_default_with(flags: impl FnOnce(&mut Config)) -> Result<Self, String> {
        Self::from_toml_str_with(DEFAULT_TOML, flags).map_err(|e| format!("embedded default: {e}"))
    }

    /// Parses and validates a configuration from TOML text; every key the
    /// text does not set takes the default of the rig it names
    /// ([`Config::fill_rig_defaults`]).
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        Self::from_toml_str_with(text, |_| {})
    }

    /// [`Config::from_toml_str`] with a command line's flags (`--driver`,
    /// `--pacing`) applied by `flags` over the text's values, before the
    /// defaults follow the rig and before the check: a flag wins over the
    /// file.
    pub fn from_toml_str_with(
        text: &str,
        flags: impl FnOnce(&mut Config),
    ) -> Result<Self, ConfigError> {
        let mut config: Config = toml::from_str(text)
            .map_err(|e| ConfigError::Syntax(describe_config_toml_error(text, &e)))?;
        let table: toml::Table = toml::from_str(text).unwrap_or_default();
        sections_are_tables(text, &table).map_err(ConfigError::Syntax)?;
        flags(&mut config);
        config.fill_rig_defaults(&table);
        config.validate().map_err(|e| default_named(text, e))?;
        Ok(config)
    }

    /// The one rule for defaults, the same with or without a file: a key
    /// that `table` does not set follows the rig it drives. On the
    /// simulated rig (`[driver] kind = "mock"`, the default) the
    /// supervisor arms at start and tolerates [`SIMULATED_TIMING_DEFAULT_S`]
    /// of missed deadlines and [`BLIND_DRIVE_MAX_S`] of failed reads (a
    /// desktop kernel stalls; only the simulated body can fall); a serial
    /// board keeps the lab's limits (the struct defaults: 5 ticks each, no
    /// arm at start) and the board's clock paces the loop. On either, the
    /// excitation's amplitude is [`EXCITATION_SHARE_DEFAULT`] of
    /// `control.v_max` (3 V of the paper's 24 V).
    pub fn fill_rig_defaults(&mut self, table: &toml::Table) {
        let rate_hz = self.loop_.rate_hz;
        match self.driver {
            DriverConfig::Mock => {
                let s = &mut self.supervisor;
                if !sets(table, "supervisor.arm_at_start") {
                    s.arm_at_start = true;
                }
                if !sets(table, "supervisor.timing_fault_ticks") {
                    s.timing_fault_ticks = ticks_within(SIMULATED_TIMING_DEFAULT_S, rate_hz);
                }
                if !sets(table, "supervisor.sensor_fail_ticks") {
                    s.sensor_fail_ticks = ticks_within(BLIND_DRIVE_MAX_S, rate_hz);
                }
            }
            DriverConfig::Serial(_) => {
                if !sets(table, "loop.pacing") {
                    self.loop_.pacing = PacingConfig::Device;
                }
            }
        }
        if !sets(table, "excitation.amplitude_v") {
            self.excitation.amplitude_v = EXCITATION_SHARE_DEFAULT * self.control.v_max;
        }
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigFileError> {
        Self::load_with(path, |_| {})
    }

    /// [`Config::load`] with a command line's flags applied by `flags`
    /// ([`Config::from_toml_str_with`]).
    pub fn load_with(
        path: &Path,
        flags: impl FnOnce(&mut Config),
    ) -> Result<Self, ConfigFileError> {
        let fail = |error| ConfigFileError {
            path: path.to_path_buf(),
            error,
        };
        let text = read_text_file(path, CONFIG_FILE_MAX_BYTES)
            .map_err(|e| fail(ConfigFileProblem::Read(e)))?;
        Self::from_toml_str_with(&text, flags).map_err(|e| fail(e.into()))
    }

    /// The calibration the daemon starts with, and its hash: the file that
    /// `calibration_file` names, read and checked in full
    /// ([`CalibrationFile::load`]), or else `[calibration]` (hash 0). The
    /// daemon's start and `daqd --check` both call this, so that what the
    /// check passes the start takes.
    pub fn load_calibration(&self) -> Result<(CellCalibration, u64), CalibrationError> {
        match &self.calibration_file {
            Some(path) => {
                let (file, hash) = CalibrationFile::load(path)?;
                Ok((file.to_cells(), hash))
            }
            None => Ok((self.calibration, 0)),
        }
    }

    /// What the control stack is built from: the sections it reads, and the
    /// loop's period.
    pub fn stack(&self) -> StackConfig {
        StackConfig {
            period_s: self.loop_.period(),
            model: self.model,
            estimator: self.estimator,
            observer: self.observer,
            control: self.control,
            calibration: self.calibration,
        }
    }

    /// The configuration as TOML text (what `--print-config` shows).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot render: {e}\n"))
    }

    /// Checks every section's ranges; the first problem names its key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let l = &self.loop_;
        ConfigError::range(
            "loop.rate_hz",
            l.rate_hz >= 10.0 && l.rate_hz <= 20_000.0,
            "a rate from 10 to 20000 Hz (10 Hz: a tick well inside the upright body's 160 ms fall time constant; 20 kHz: a 50 us tick is the least its read, step and write fit in)",
            l.rate_hz,
        )?;
        ConfigError::range(
            "loop.priority",
            l.priority <= 99,
            "0 (no SCHED_FIFO) or 1 to 99 (Linux's SCHED_FIFO priorities)",
            l.priority,
        )?;
        let half_period_us = 0.5e6 / l.rate_hz;
        ConfigError::range(
            "loop.spin_us",
            f64::from(l.spin_us) <= half_period_us,
            &format!(
                "0 to {} us (half the tick at loop.rate_hz = {}: spinning longer busy-waits most of the CPU away)",
                readable(half_period_us.floor()),
                readable(l.rate_hz)
            ),
            l.spin_us,
        )?;
        ConfigError::range(
            "loop.prefault_stack_kib",
            l.prefault_stack_kib <= PREFAULT_STACK_MAX_KIB,
            &format!(
                "0 to {PREFAULT_STACK_MAX_KIB} KiB (half the loop thread's 2 MiB stack: prefaulting more overflows it)"
            ),
            l.prefault_stack_kib,
        )?;
        let period_us = (1e6 / l.rate_hz).floor();
        ConfigError::range(
            "loop.cpu_dma_latency_us",
            l.cpu_dma_latency_us == -1
                || (l.cpu_dma_latency_us >= 0 && f64::from(l.cpu_dma_latency_us) <= period_us),
            &format!(
                "-1 (do not ask for the CPU latency QoS) or 0 to {} us (one tick at loop.rate_hz = {}: an idle state slower to leave than a tick costs whole deadlines)",
                readable(period_us),
                readable(l.rate_hz)
            ),
            l.cpu_dma_latency_us,
        )?;
        if let Some(cpu) = l.cpu {
            ConfigError::range(
                "loop.cpu",
                cpu < 1024,
                "a CPU number from 0 to 1023 (what sched_setaffinity's CPU set holds)",
                cpu,
            )?;
        }
        self.model.validate()?;
        self.supervisor
            .validate(l.rate_hz, matches!(self.driver, DriverConfig::Mock))?;
        self.ipc.validate()?;
        if l.lock_memory {
            self.ipc.validate_locked()?;
        }
        self.control.bounds.validate()?;
        ConfigError::range(
            "control.v_max",
            self.control.v_max > 0.0 && self.control.v_max <= 48.0,
            "a voltage above 0 and at most 48 V (the H-bridge's largest supply, as driver.supply_v; the paper's motor is a 24 V one)",
            self.control.v_max,
        )?;
        self.control.joint.validate()?;
        self.control.operational.validate()?;
        self.control
            .bounds
            .contain(&self.control.joint, &self.control.operational)?;
        self.observer.validate(l.rate_hz)?;
        self.excitation.validate(l.rate_hz, self.control.v_max)?;
        self.estimator.validate(l.period())?;
        self.calibration.validate()?;
        if let DriverConfig::Serial(serial) = &self.driver {
            serial.validate(l.rate_hz)?;
            ConfigError::require(
                "loop.pacing",
                l.pacing == PacingConfig::Device,
                "\"device\" with [driver] kind = \"serial\" (the board's sample clock paces the loop)",
            )?;
            ConfigError::require(
                "control.v_max",
                self.control.v_max <= serial.supply_v,
                "at most driver.supply_v (the bridge cannot apply more)",
            )?;
        }
        self.mock.validate().map_err(|e| match e {
            drivers::mock::MockConfigError::Invalid { key, expected } => ConfigError::Invalid {
                key: format!("mock.{key}"),
                expected,
            },
            other => ConfigError::Syntax(other.to_string()),
        })
    }
}

impl From<&Config> for StackConfig {
    fn from(config: &Config) -> Self {
        config.stack()
    }
}

/// The daemon's configuration as it announced it on `subscriber`
/// ([`daq_ipc::open_config_subscriber`]): the first announcement that
/// parses, waiting up to `wait`; `None` if none comes by then.
pub fn receive_config(
    subscriber: &daq_ipc::ConfigSubscriber,
    wait: std::time::Duration,
) -> Option<Config> {
    daq_ipc::receive_announced(subscriber, wait, |text| Config::from_toml_str(text).ok())
}

/// A refusal of a key that `text` does not set says so: the value is its
/// default, which the file's other settings (a rate, say) do not fit.
fn default_named(text: &str, error: ConfigError) -> ConfigError {
    let ConfigError::Invalid { key, expected } = error else {
        return error;
    };
    let table: toml::Table = toml::from_str(text).unwrap_or_default();
    let expected = if sets(&table, &key) {
        expected
    } else {
        format!(
            "{expected} (its default: the file does not set it; write {key} for these settings)"
        )
    };
    ConfigError::Invalid { key, expected }
}

/// Whether `table` sets the dotted `key` (`supervisor.timing_fault_ticks`).
fn sets(table: &toml::Table, key: &str) -> bool {
    let mut parts = key.split('.');
    parts
        .next()
        .and_then(|first| table.get(first))
        .and_then(|v| parts.try_fold(v, |v, part| v.get(part)))
        .is_some()
}

/// A configuration's TOML error as [`describe_toml_error`] says it, except
/// that a section written as an array of tables (`[[loop]]`) is named as
/// the table it is: the configuration has no arrays of tables.
/// Every section the file gives is a table: `loop = []` (which serde
/// would take as an empty `[loop]`) or `loop = 5` is refused by name.
fn sections_are_tables(text: &str, table: &toml::Table) -> Result<(), String> {
    let sections = match toml::Table::try_from(Config::default()) {
        Ok(defaults) => defaults,
        Err(_) => return Ok(()),
    };
    for (key, value) in table {
        if !sections.get(key).is_some_and(toml::Value::is_table) || value.is_table() {
            continue;
        }
        let line = text
            .lines()
            .position(|l| {
                l.trim_start()
                    .strip_prefix(key.as_str())
                    .is_some_and(|rest| rest.trim_start().starts_with('='))
            })
            .map_or(String::new(), |i| format!("line {}: ", i + 1));
        return Err(format!(
            "{line}{key}: expected a table, written [{key}], got {} {value}",
            match value {
                toml::Value::Array(_) => "an array",
                toml::Value::String(_) => "a string",
                _ => "a value",
            }
        ));
    }
    Ok(())
}

fn describe_config_toml_error(text: &str, error: &toml::de::Error) -> String {
    let header = text.lines().enumerate().find_map(|(i, line)| {
        let name = line.trim().strip_prefix("[[")?.split("]]").next()?.trim();
        Some((i + 1, name.to_owned()))
    });
    match header {
        Some((line, name)) => format!(
            "line {line}: [[{name}]]: {name} is a table, written [{name}], not an array of tables"
        ),
        None => describe_toml_error(text, error),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use daq_core::control::{ControllerMode, GainCeilings};
    use daq_core::plant::{self, ZMP_OUTSIDE_MAX_S, ticks_within};

    #[test]
    fn a_default_that_the_files_settings_do_not_fit_is_named_as_the_default() {
        let e = refusal("[loop]\nrate_hz = 10\n[driver]\nkind = \"serial\"\n");
        assert!(
            e.starts_with("supervisor.sensor_fail_ticks: expected 1 to 1 ticks")
                && e.ends_with("got 5 (its default: the file does not set it; write supervisor.sensor_fail_ticks for these settings)"),
            "{e}"
        );
        // A value the file sets is refused as it was.
        let e = refusal(
            "[loop]\nrate_hz = 10\n[supervisor]\nsensor_fail_ticks = 5\n[driver]\nkind = \"serial\"\n",
        );
        assert!(e.ends_with("got 5"), "{e}");
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = Config::default();
        assert_eq!((c.control.joint.kp, c.control.joint.kv), (0.04, 0.0025));
        assert_eq!(
            (c.control.operational.kp, c.control.operational.kv),
            (30.0, 1.0)
        );
        assert_eq!((c.observer.k1z, c.observer.k2z), (50.0, 50.0));
        assert_eq!(c.control.v_max, 24.0);
        c.validate().unwrap();
    }

    #[test]
    fn a_section_given_as_a_value_is_refused_by_name() {
        let e = Config::from_toml_str("loop = []\n")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "line 1: loop: expected a table, written [loop], got an array []"
        );
    }

    #[test]
    fn unknown_key_is_named_with_line_and_table() {
        let e = Config::from_toml_str(
            "[control]\nmode = \"joint\"\n\n[control.joint]\nkp = 0.04\nkp3 = 1\n",
        )
        .unwrap_err();
        let text = e.to_string();
        assert!(
            text.starts_with("line 6, column 1: unknown field `kp3`"),
            "{text}"
        );
        assert!(text.ends_with("(in [control.joint])"), "{text}");
    }

    #[test]
    fn out_of_range_values_name_their_key() {
        let cases = [
            ("[loop]\nrate_hz = 1\n", "loop.rate_hz"),
            ("[model]\nra = 0\n", "model.ra"),
            ("[control]\nv_max = 100\n", "control.v_max"),
            (
                "[control.operational]\nq_limit_deg = 95\n",
                "control.operational.q_limit_deg",
            ),
            (
                "[estimator]\nvelocity_cutoff_hz = 900\n",
                "estimator.velocity_cutoff_hz",
            ),
            (
                "[calibration]\ngain = [1, 1, 0, 1]\n",
                "calibration.gain[0]",
            ),
            ("[mock.plant]\nfc = -1\n", "mock.plant.fc"),
            ("[mock.cells]\nadc_bits = 40\n", "mock.cells.adc_bits"),
        ];
        for (text, key) in cases {
            let e = Config::from_toml_str(text).unwrap_err();
            assert!(
                e.to_string().starts_with(&format!("{key}: expected")),
                "{text}: {e}"
            );
        }
    }

    #[test]
    fn wrong_type_and_bad_mode_are_refused_with_their_line() {
        let e = Config::from_toml_str("[control]\nmode = \"sideways\"\n").unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        assert!(e.to_string().contains("joint"), "{e}");
        let e = Config::from_toml_str("[observer]\nk1z = \"fifty\"\n").unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
    }

    #[test]
    fn a_serial_driver_needs_device_pacing_and_a_port() {
        let serial = "[driver]\nkind = \"serial\"\nport = \"/dev/ttyACM0\"\n";
        // Device pacing is a serial board's default; timer pacing is refused.
        assert_eq!(
            Config::from_toml_str(serial).unwrap().loop_.pacing,
            PacingConfig::Device
        );
        let e =
            Config::from_toml_str(&format!("[loop]\npacing = \"timer\"\n{serial}")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "loop.pacing: expected \"device\" with [driver] kind = \"serial\" (the board's sample clock paces the loop)"
        );
        let c = Config::from_toml_str(&format!("[loop]\npacing = \"device\"\n{serial}")).unwrap();
        let DriverConfig::Serial(s) = &c.driver else {
            panic!("{:?}", c.driver);
        };
        assert_eq!((s.port.to_str(), s.watchdog_ms), (Some("/dev/ttyACM0"), 5));
        let e = Config::from_toml_str(&format!(
            "[loop]\npacing = \"device\"\n{serial}watchdog_ms = 0\n"
        ))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "driver.watchdog_ms: expected 1 to 50 ms (a daemon killed outright leaves the last voltage on this long: at the full 24 V the body turns 7 deg in 50 ms), got 0"
        );
        let e = Config::from_toml_str("[driver]\nkind = \"usb\"\n").unwrap_err();
        assert!(
            e.to_string().contains("mock") && e.to_string().contains("serial"),
            "{e}"
        );
        let back = Config::from_toml_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
    }

    fn refusal(text: &str) -> String {
        Config::from_toml_str(text).expect_err(text).to_string()
    }

    #[test]
    fn a_gain_a_command_would_refuse_is_refused_in_the_configuration() {
        let e = refusal("[control.joint]\nkp = 1e300\n");
        assert_eq!(
            e,
            "control.joint.kp: expected a gain within control.bounds.joint_kp = [0.005, 0.2] N m/rad (a command could set no other), got 1e300"
        );
        for (text, key, bound) in [
            (
                "[control.joint]\nkv = 0.5\n",
                "control.joint.kv",
                "control.bounds.joint_kv = [0, 0.02] N m s/rad",
            ),
            (
                "[control.operational]\nkp = 150\n",
                "control.operational.kp",
                "control.bounds.operational_kp = [1, 100] 1/s^2",
            ),
            (
                "[control.operational]\nkv = 1e-300\n[control.bounds]\noperational_kv = [0.5, 20]\n",
                "control.operational.kv",
                "control.bounds.operational_kv = [0.5, 20] 1/s",
            ),
        ] {
            let e = refusal(text);
            assert!(
                e.starts_with(&format!("{key}: expected a gain within {bound}")),
                "{e}"
            );
        }
        assert!(
            refusal(
                "[control.operational]\nkv = 1e-300\n[control.bounds]\noperational_kv = [0.5, 20]\n"
            )
            .ends_with("got 1e-300")
        );
        // At the bounds' ends, and the bounds widened: accepted, as a command would be.
        Config::from_toml_str("[control.joint]\nkp = 0.2\nkv = 0\n").unwrap();
        Config::from_toml_str(
            "[control.bounds]\njoint_kp = [0.005, 1]\n[control.joint]\nkp = 0.9\n",
        )
        .unwrap();
    }

    #[test]
    fn gain_bounds_are_sane_and_below_the_plants_ceilings() {
        assert_eq!(
            GainCeilings::of_the_paper(),
            GainCeilings {
                joint_kp: 38.0,
                joint_kv: 0.038,
                operational_kp: 61_000.0,
                operational_kv: 61.0,
            }
        );
        let e = refusal("[control.bounds]\njoint_kp = [0.005, 1e300]\n");
        assert_eq!(
            e,
            "control.bounds.joint_kp: expected [min, max] with 0 < min <= max <= 38 N m/rad (at 38 N m/rad, one encoder count (0.09 deg) already asks for the paper's full 24 V: a larger gain is a relay on the quantisation, not a bound), got [0.005, 1e300]"
        );
        for text in [
            "[control.bounds]\njoint_kp = [0, 0.2]\n",
            "[control.bounds]\njoint_kp = [0.2, 0.1]\n",
            "[control.bounds]\njoint_kp = [nan, 0.2]\n",
            "[control.bounds]\njoint_kv = [-1, 0.02]\n",
            "[control.bounds]\njoint_kv = [0, 0.05]\n",
            "[control.bounds]\noperational_kp = [0, 100]\n",
            "[control.bounds]\noperational_kp = [1, 1e5]\n",
            "[control.bounds]\noperational_kv = [0, inf]\n",
        ] {
            let e = refusal(text);
            assert!(e.starts_with("control.bounds."), "{text}: {e}");
        }
        Config::from_toml_str(
            "[control.bounds]\njoint_kp = [0.001, 38]\njoint_kv = [0, 0.038]\noperational_kp = [1, 61000]\noperational_kv = [0, 61]\n",
        )
        .unwrap();
    }

    #[test]
    fn the_time_limits_follow_from_the_papers_plant() {
        // Full voltage: 96 rad/s^2; 50 ms of it turns the body 7 deg, 100 ms 27.
        let a = plant::full_acceleration();
        assert!((a - 95.87).abs() < 0.01, "{a}");
        let turned = |t: f64| (0.5 * a * t * t).to_degrees();
        assert!((turned(BLIND_DRIVE_MAX_S) - 6.9).abs() < 0.05);
        assert!((turned(0.1) - 27.5).abs() < 0.05);
        // The whole rig about a foot's edge: sqrt(height / g) = 0.14 s.
        let m = NominalModel::default();
        assert!(((m.height / m.g).sqrt() - 0.1446).abs() < 1e-3);
        assert!(ZMP_OUTSIDE_MAX_S < (m.height / m.g).sqrt());
        assert_eq!(
            (ticks_within(0.05, 1000.0), ticks_within(0.05, 10.0)),
            (50, 1)
        );
    }

    #[test]
    fn supervisor_counts_are_bounded_in_time() {
        let e = refusal("[supervisor]\nsensor_fail_ticks = 4294967295\n");
        assert_eq!(
            e,
            "supervisor.sensor_fail_ticks: expected 1 to 50 ticks (50 ms at 1000 Hz: a dead sensor must not drive on its last value longer; at the full 24 V the body turns 7 deg in 50 ms), got 4294967295"
        );
        // A real rig drives blind for at most 50 ms; the simulated one
        // (the default driver) may wait out 1 s of a desktop's stalls.
        let e = refusal("[driver]\nkind = \"serial\"\n[supervisor]\ntiming_fault_ticks = 51\n");
        assert!(
            e.starts_with(
                "supervisor.timing_fault_ticks: expected 1 to 50 ticks (50 ms at 1000 Hz"
            ),
            "{e}"
        );
        let e = refusal("[supervisor]\ntiming_fault_ticks = 1001\n");
        assert!(
            e.starts_with(
                "supervisor.timing_fault_ticks: expected 1 to 1000 ticks (1000 ms at 1000 Hz: on the simulated rig"
            ),
            "{e}"
        );
        Config::from_toml_str("[supervisor]\ntiming_fault_ticks = 1000\n").unwrap();
        let e = refusal("[supervisor]\nzmp_ticks = 101\n");
        assert!(
            e.starts_with("supervisor.zmp_ticks: expected 1 to 100 ticks (100 ms at 1000 Hz"),
            "{e}"
        );
        assert!(
            refusal("[supervisor]\nsensor_fail_ticks = 0\n")
                .starts_with("supervisor.sensor_fail_ticks")
        );
        // The same 50 ms at 2 kHz is 100 ticks; at 10 Hz one tick.
        Config::from_toml_str("[loop]\nrate_hz = 2000\n[supervisor]\nsensor_fail_ticks = 100\ntiming_fault_ticks = 100\n")
            .unwrap();
        assert!(
            refusal("[loop]\nrate_hz = 10\n[estimator]\nvelocity_cutoff_hz = 2\n[driver]\nkind = \"serial\"\n[supervisor]\nsensor_fail_ticks = 1\nzmp_ticks = 1\ntiming_fault_ticks = 2\n")
                .starts_with("supervisor.timing_fault_ticks: expected 1 to 1 ticks")
        );
        Config::from_toml_str(
            "[supervisor]\nsensor_fail_ticks = 50\ntiming_fault_ticks = 50\nzmp_ticks = 100\n",
        )
        .unwrap();
        let e = refusal("[supervisor]\narm_window_deg = 20\nq_limit_deg = 10\n");
        assert!(
            e.starts_with("supervisor.arm_window_deg: expected at most supervisor.q_limit_deg"),
            "{e}"
        );
    }

    #[test]
    fn ipc_sizes_keep_the_shared_memory_to_a_few_mb() {
        let e = refusal("[ipc]\nstate_buffer = 1099511627776\n");
        assert!(
            e.starts_with("ipc.state_buffer: expected 1 to 32768 samples"),
            "{e}"
        );
        assert!(e.ends_with("got 1099511627776"), "{e}");
        assert!(
            refusal("[ipc]\nmax_subscribers = 17\n")
                .starts_with("ipc.max_subscribers: expected 1 to 16")
        );
        assert!(
            refusal("[ipc]\nmax_clients = 1000\n").starts_with("ipc.max_clients: expected 1 to 16")
        );
        assert!(
            refusal("[ipc]\nevents_history = 1025\n")
                .starts_with("ipc.events_history: expected 0 to 1024 events")
        );
        // Locked, the state segment stays within 16 x 1026 slots (4.5 MB).
        let e = refusal("[ipc]\nstate_buffer = 4096\n");
        assert_eq!(
            e,
            "ipc.state_buffer: expected at most 2050 samples with ipc.max_subscribers = 8 and loop.lock_memory = true (the state segment, max_subscribers x (state_buffer + 2) slots of 276 B, is pinned in RAM: at most 16416 slots, 4.5 MB), got 4096"
        );
        Config::from_toml_str("[ipc]\nstate_buffer = 2050\n").unwrap();
        Config::from_toml_str("[ipc]\nstate_buffer = 4096\nmax_subscribers = 4\n").unwrap();
        Config::from_toml_str("[ipc]\nstate_buffer = 1024\nmax_subscribers = 16\n").unwrap();
        Config::from_toml_str("[loop]\nlock_memory = false\n[ipc]\nstate_buffer = 32768\n")
            .unwrap();
        let defaults = Config::default().ipc.shared_memory_bytes();
        assert!((3_800_000..4_100_000).contains(&defaults), "{defaults}");
        let mut most = Config::default().ipc;
        (
            most.max_subscribers,
            most.state_buffer,
            most.max_clients,
            most.events_history,
        ) = (16, 1024, 16, 1024);
        assert!(
            most.shared_memory_bytes() < 8_000_000,
            "{}",
            most.shared_memory_bytes()
        );
    }

    #[test]
    fn every_other_number_has_its_range() {
        for (text, start) in [
            (
                "[loop]\nrate_hz = nan\n",
                "loop.rate_hz: expected a rate from 10 to 20000 Hz",
            ),
            (
                "[loop]\nspin_us = 600\n",
                "loop.spin_us: expected 0 to 500 us",
            ),
            (
                "[loop]\nprefault_stack_kib = 8192\n",
                "loop.prefault_stack_kib: expected 0 to 1024 KiB",
            ),
            (
                "[loop]\ncpu_dma_latency_us = -2\n",
                "loop.cpu_dma_latency_us: expected -1 (do not ask for the CPU latency QoS) or 0 to 1000 us",
            ),
            (
                "[loop]\ncpu_dma_latency_us = 1001\n",
                "loop.cpu_dma_latency_us: expected -1 (do not ask for the CPU latency QoS) or 0 to 1000 us",
            ),
            (
                "[loop]\ncpu = 4096\n",
                "loop.cpu: expected a CPU number from 0 to 1023",
            ),
            (
                "[model]\nm2 = 20.66\n",
                "model.m2: expected 0.0002066 to 2.066 kg (within a factor 100 of Table 1's 0.02066 kg",
            ),
            ("[model]\nkb = -1\n", "model.kb: expected 0 to 3.7 V s/rad"),
            ("[model]\ng = 98.1\n", "model.g: expected 9.7 to 9.9 m/s^2"),
            (
                "[observer]\nk1z = 1e5\n",
                "observer.k1z: expected a number above 0 and at most 61000 rad^2/s^2",
            ),
            (
                "[observer]\nk2z = 4000\n",
                "observer.k2z: expected a number above 0 and at most 3141 rad/s",
            ),
            (
                "[estimator]\ncounts_per_rev = 4294967295\n",
                "estimator.counts_per_rev: expected 4 to 4000000 counts",
            ),
            (
                "[estimator]\nvelocity_cutoff_hz = 0.5\n",
                "estimator.velocity_cutoff_hz: expected a frequency from 1 Hz to below half the loop rate, 500 Hz",
            ),
            (
                "[calibration]\noffset = [0, nan, 0, 0]\n",
                "calibration.offset[1]: expected an offset within",
            ),
            (
                "[calibration]\nmount_y = 3\n",
                "calibration.mount_y: expected a position within +-0.5 m",
            ),
            (
                "[supervisor]\nqd_limit = 1e9\n",
                "supervisor.qd_limit: expected a rate above 0 and at most 1000 rad/s",
            ),
        ] {
            let e = refusal(text);
            assert!(e.starts_with(start), "{text}: {e}");
            assert!(e.len() < 400, "readable: {e}");
        }
        let serial =
            "[loop]\npacing = \"device\"\n[driver]\nkind = \"serial\"\nport = \"/dev/ttyACM0\"\n";
        for (extra, start) in [
            ("baud = 300\n", "driver.baud: expected 9600 to 4000000 baud"),
            (
                "supply_v = 1e300\n",
                "driver.supply_v: expected a voltage above 0 and at most 48 V",
            ),
            (
                "watchdog_ms = 60000\n",
                "driver.watchdog_ms: expected 1 to 50 ms",
            ),
            (
                "handshake_timeout_ms = 4294967295\n",
                "driver.handshake_timeout_ms: expected 10 to 60000 ms",
            ),
            (
                "reconnect_interval_ms = 1\n",
                "driver.reconnect_interval_ms: expected 10 to 60000 ms",
            ),
        ] {
            let e = refusal(&format!("{serial}{extra}"));
            assert!(e.starts_with(start), "{extra}: {e}");
        }
        let e = refusal(
            &format!("{serial}watchdog_ms = 2\n[supervisor]\nzmp_ticks = 20\n")
                .replace("[loop]\n", "[loop]\nrate_hz = 200\n"),
        );
        assert!(
            e.starts_with(
                "driver.watchdog_ms: expected at least one tick, 5 ms at loop.rate_hz = 200"
            ),
            "{e}"
        );
    }

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("daq-config-{}-{name}", std::process::id()))
    }

    #[test]
    fn only_a_regular_file_of_bounded_size_is_read() {
        let fifo = temp("fifo.toml");
        let _ = std::fs::remove_file(&fifo);
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: mkfifo(3) on a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let started = std::time::Instant::now();
        let e = Config::load(&fifo).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "{}: cannot read: a FIFO, not a regular file",
                fifo.display()
            )
        );
        assert!(started.elapsed() < std::time::Duration::from_secs(1));
        let _ = std::fs::remove_file(&fifo);
        let e = Config::load(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "/dev/zero: cannot read: a character device, not a regular file"
        );
        let e = Config::load(&std::env::temp_dir()).unwrap_err().to_string();
        assert!(
            e.ends_with("cannot read: a directory, not a regular file"),
            "{e}"
        );
        let big = temp("big.toml");
        std::fs::write(&big, vec![b'#'; (CONFIG_FILE_MAX_BYTES + 1) as usize]).unwrap();
        let e = Config::load(&big).unwrap_err().to_string();
        assert!(
            e.ends_with(
                "cannot read: 1048577 bytes, more than the 1048576 a file of this kind may have"
            ),
            "{e}"
        );
        std::fs::write(&big, "[control.joint]\nkp = 0.05\n").unwrap();
        assert_eq!(Config::load(&big).unwrap().control.joint.kp, 0.05);
        let _ = std::fs::remove_file(&big);
    }

    #[test]
    fn the_start_and_the_check_load_the_calibration_alike() {
        let c = Config::default();
        assert_eq!(c.load_calibration().unwrap(), (c.calibration, 0));
        let file = temp("cal.toml");
        let text = "version = 1\ndate = \"2026-12-13T05:10:00Z\"\n[cells]\nx = [0.04, -0.04, -0.04, 0.04]\n\
            y = [0.04, 0.04, -0.04, -0.04]\ngain = [2.06e-4, 1.93e-4, 2.11e-4, 1.97e-4]\noffset = [412.0, -287.0, 153.0, -96.0]\n";
        std::fs::write(&file, text).unwrap();
        let with_file = Config {
            calibration_file: Some(file.clone()),
            ..Config::default()
        };
        let (cells, hash) = with_file.load_calibration().unwrap();
        assert_eq!(cells.gain[2], 2.11e-4);
        assert_eq!(hash, crate::calibration_file::calibration_hash(text));
        std::fs::write(&file, text.replace("1.93e-4", "-1.93e-4")).unwrap();
        let e = with_file.load_calibration().unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "{}: cells.gain[1] = -0.000193: expected a gain > 0 (N per count)",
                file.display()
            )
        );
        let _ = std::fs::remove_file(&file);
        let e = with_file.load_calibration().unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: cannot read: ", file.display())),
            "{e}"
        );
    }

    #[test]
    fn printed_config_reads_back_the_same() {
        let mut c = Config::default();
        c.mock.disturbance = drivers::mock::DisturbanceConfig::E3;
        c.control.mode = ControllerMode::Operational;
        let back = Config::from_toml_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
    }
}
