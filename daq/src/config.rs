//! The daemon's configuration: one TOML file for plant, nominal model,
//! gains, observer, filter, calibration and scenario, with the paper's
//! values as defaults. Unknown keys and out-of-range values are refused with
//! a message naming the key.
//!
//! ```
//! let config = daq::Config::from_toml_str("[control.joint]\nkp = 0.05\n").unwrap();
//! assert_eq!(config.control.joint.kp, 0.05);
//! let error = daq::Config::from_toml_str("[observer]\nk1z = -1\n").unwrap_err();
//! assert_eq!(error.to_string(), "observer.k1z: expected a number > 0");
//! ```

use std::path::{Path, PathBuf};

use drivers::mock::MockConfig;
use serde::{Deserialize, Serialize};

use crate::calibration::CellCalibration;
use crate::control::{ControllerMode, JointGains, OperationalGains};
use crate::estimator::EstimatorConfig;
use crate::ipc::IpcConfig;
use crate::model::NominalModel;
use crate::observer::ObserverConfig;
use crate::supervisor::SupervisorConfig;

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
}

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
    /// Refuse to run unless SCHED_FIFO, mlockall and pinning are granted.
    pub require_rt: bool,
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
}

/// The range each gain may be set to by command (`[control.bounds]`):
/// `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainBounds {
    /// Joint kp1, N m/rad.
    pub joint_kp: [f64; 2],
    /// Joint kv1, N m s/rad.
    pub joint_kv: [f64; 2],
    /// Operational kp2, 1/s^2.
    pub operational_kp: [f64; 2],
    /// Operational kv2, 1/s.
    pub operational_kv: [f64; 2],
}

impl Default for GainBounds {
    fn default() -> Self {
        Self {
            joint_kp: [0.005, 0.2],
            joint_kv: [0.0, 0.02],
            operational_kp: [1.0, 100.0],
            operational_kv: [0.0, 20.0],
        }
    }
}

impl GainBounds {
    fn validate(&self) -> Result<(), ConfigError> {
        for (key, [lo, hi]) in [
            ("control.bounds.joint_kp", self.joint_kp),
            ("control.bounds.joint_kv", self.joint_kv),
            ("control.bounds.operational_kp", self.operational_kp),
            ("control.bounds.operational_kv", self.operational_kv),
        ] {
            ConfigError::require(
                key,
                lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi,
                "[min, max] with 0 <= min <= max",
            )?;
        }
        Ok(())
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
    fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::require(
            "driver.port",
            !self.port.as_os_str().is_empty(),
            "the board's serial port, e.g. /dev/serial/by-id/usb-...",
        )?;
        ConfigError::require("driver.baud", self.baud > 0, "a baud rate > 0")?;
        ConfigError::require(
            "driver.supply_v",
            self.supply_v.is_finite() && self.supply_v > 0.0 && self.supply_v <= 48.0,
            "a voltage above 0 and at most 48 V",
        )?;
        ConfigError::require(
            "driver.watchdog_ms",
            (1..=1000).contains(&self.watchdog_ms),
            "1 to 1000 ms",
        )?;
        ConfigError::require(
            "driver.handshake_timeout_ms",
            (10..=60_000).contains(&self.handshake_timeout_ms),
            "10 to 60000 ms",
        )?;
        ConfigError::require(
            "driver.reconnect_interval_ms",
            (10..=60_000).contains(&self.reconnect_interval_ms),
            "10 to 60000 ms",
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

/// Controller choice and limits (`[control]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// `joint` (Eq. 20) or `operational` (Eq. 23).
    pub mode: ControllerMode,
    /// Subtract the observer's estimate from `u` (the paper's
    /// "compensation"). The observer runs either way, for the computed ZMP.
    pub compensation: bool,
    /// Voltage limit, V.
    pub v_max: f64,
    /// Joint-space gains.
    pub joint: JointGains,
    /// Operational-space gains.
    pub operational: OperationalGains,
    /// What gains a command may set.
    pub bounds: GainBounds,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            mode: ControllerMode::Joint,
            compensation: true,
            v_max: 24.0,
            joint: JointGains::default(),
            operational: OperationalGains::default(),
            bounds: GainBounds::default(),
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

    /// Parses and validates a configuration from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Config =
            toml::from_str(text).map_err(|e| ConfigError::Syntax(describe_toml_error(text, &e)))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigFileError> {
        let fail = |error| ConfigFileError {
            path: path.to_path_buf(),
            error,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(ConfigFileProblem::Read(e)))?;
        Self::from_toml_str(&text).map_err(|e| fail(e.into()))
    }

    /// The configuration as TOML text (what `--print-config` shows).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot render: {e}\n"))
    }

    /// Checks every section's ranges; the first problem names its key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::require(
            "loop.rate_hz",
            self.loop_.rate_hz >= 10.0 && self.loop_.rate_hz <= 20_000.0,
            "a rate from 10 to 20000 Hz",
        )?;
        ConfigError::require(
            "loop.priority",
            self.loop_.priority <= 99,
            "0 (no SCHED_FIFO) or 1 to 99",
        )?;
        ConfigError::require("loop.spin_us", self.loop_.spin_us < 1000, "below 1000 us")?;
        ConfigError::require(
            "loop.prefault_stack_kib",
            self.loop_.prefault_stack_kib <= 8192,
            "at most 8192 KiB",
        )?;
        if let Some(cpu) = self.loop_.cpu {
            ConfigError::require("loop.cpu", cpu < 1024, "a CPU number below 1024")?;
        }
        self.model.validate()?;
        self.supervisor.validate()?;
        self.ipc.validate()?;
        self.control.bounds.validate()?;
        ConfigError::require(
            "control.v_max",
            self.control.v_max > 0.0 && self.control.v_max <= 48.0,
            "a voltage above 0 and at most 48 V",
        )?;
        self.control.joint.validate()?;
        self.control.operational.validate()?;
        self.observer.validate()?;
        self.estimator.validate(self.loop_.period())?;
        self.calibration.validate()?;
        if let DriverConfig::Serial(serial) = &self.driver {
            serial.validate()?;
            ConfigError::require(
                "loop.pacing",
                self.loop_.pacing == PacingConfig::Device,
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
                expected: expected.to_owned(),
            },
            other => ConfigError::Syntax(other.to_string()),
        })
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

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
            ("[calibration]\ngain = [1, 1, 0, 1]\n", "calibration.gain"),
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
        let e = Config::from_toml_str(serial).unwrap_err();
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
        assert_eq!(e.to_string(), "driver.watchdog_ms: expected 1 to 1000 ms");
        let e = Config::from_toml_str("[driver]\nkind = \"usb\"\n").unwrap_err();
        assert!(
            e.to_string().contains("mock") && e.to_string().contains("serial"),
            "{e}"
        );
        let back = Config::from_toml_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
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
