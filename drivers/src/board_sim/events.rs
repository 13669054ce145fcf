//! What the emulated board did, for its log.

use std::fmt;

/// Something the board did, for its log.
#[derive(Debug, Clone, PartialEq)]
pub enum SimEvent {
    /// A host said hello.
    Session {
        /// The host's protocol version.
        host_version: u16,
        /// The watchdog applied, ms.
        watchdog_ms: u16,
    },
    /// A host of another protocol version was refused.
    VersionRefused {
        /// The host's protocol version.
        host_version: u16,
    },
    /// The bridge drives.
    OutputEnabled,
    /// The bridge opened on command (or for a new session).
    OutputDisabled,
    /// The watchdog opened the bridge.
    WatchdogTripped {
        /// Time since the last command that fed it, ms.
        since_ms: u32,
    },
    /// A fault of the board's own was injected.
    FaultInjected {
        /// The FAULT code reported, if one was.
        code: Option<u16>,
        /// The status bits shown.
        status: u16,
    },
    /// The current limit opened the bridge.
    Overcurrent {
        /// The armature current, A.
        amps: f64,
    },
    /// A CLEAR_FAULT cleared a latched trip.
    FaultCleared,
    /// A stall began.
    StallBegins {
        /// Its length, in samples.
        samples: u64,
    },
    /// The stall is over.
    StallEnds,
}

impl fmt::Display for SimEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimEvent::Session {
                host_version,
                watchdog_ms,
            } => write!(
                f,
                "session: host speaks protocol {host_version}, watchdog {watchdog_ms} ms"
            ),
            SimEvent::VersionRefused { host_version } => write!(
                f,
                "refused a host of protocol {host_version} (FAULT 5), staying silent"
            ),
            SimEvent::OutputEnabled => write!(f, "output enabled"),
            SimEvent::OutputDisabled => write!(f, "output disabled (by command, or a new session)"),
            SimEvent::WatchdogTripped { since_ms } => write!(
                f,
                "watchdog tripped: no command answering a recent sample for {since_ms} ms, output off (latched)"
            ),
            SimEvent::FaultInjected { code, status } => match code {
                Some(code) => write!(f, "fault injected: FAULT {code}, status {status:#06x}"),
                None => write!(f, "fault injected: no report, status {status:#06x}"),
            },
            SimEvent::Overcurrent { amps } => write!(
                f,
                "overcurrent: {amps:.2} A over the limit, output off (latched)"
            ),
            SimEvent::FaultCleared => write!(f, "fault cleared by the host"),
            SimEvent::StallBegins { samples } => {
                write!(f, "stall: sending nothing for {samples} samples")
            }
            SimEvent::StallEnds => write!(f, "stall over"),
        }
    }
}
