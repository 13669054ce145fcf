//! Why a fault tripped, with its figures, and the way out: what the status
//! line and `daqctl status` say about a latched fault.
//!
//! ```
//! use daq_core::supervisor::{SupervisorConfig, TripCause, fault};
//!
//! let cause = TripCause {
//!     bits: fault::TIMING,
//!     misses: 9,
//!     longest_stall_ns: 8_500_000,
//!     ..TripCause::default()
//! };
//! assert_eq!(
//!     cause.explain(&SupervisorConfig::default()),
//!     "timing fault: 9 deadlines missed in a row, the longest stall 8.5 ms; limit supervisor.timing_fault_ticks = 5"
//! );
//! ```

use super::fault;
use super::limits::SupervisorConfig;

/// What the supervisor saw in the tick that latched a fault (the first
/// trip after a clear; later trips add bits, not causes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TripCause {
    /// The fault bits that tripped in that tick (0: nothing latched).
    pub bits: u32,
    /// The tick's sequence number.
    pub tick_seq: u64,
    /// Angle, rad.
    pub q: f64,
    /// Rate, rad/s.
    pub qd: f64,
    /// Deadlines missed in a row.
    pub misses: u32,
    /// Failed sensor reads in a row.
    pub sensor_fails: u32,
    /// Ticks in a row with the measured ZMP outside the support.
    pub zmp_ticks: u32,
    /// The board's own fault classes (`drivers::BoardFaults` bits) when
    /// the board reported the fault; 0 otherwise.
    pub board: u8,
    /// The longest stall in the run of missed deadlines (the later of a tick's wake-up latency and the previous tick's work time), ns.
    pub longest_stall_ns: u64,
}

/// The way out when the angle still reads off once the body stands (an
/// encoder glitch, counts lost): arm would refuse it for ever.
const ZERO_ENCODER: &str = "if it then stands but the angle still reads off (an encoder glitch), daqctl zero-encoder before arm";

impl TripCause {
    /// One clause per tripped bit, with the figure that tripped it and the
    /// configuration key that sets its limit.
    pub fn explain(&self, limits: &SupervisorConfig) -> String {
        let mut parts = Vec::new();
        for (bit, _) in fault::NAMES {
            if self.bits & bit != 0 {
                parts.push(self.clause(bit, limits));
            }
        }
        if parts.is_empty() {
            "no fault".to_owned()
        } else {
            parts.join("; ")
        }
    }

    fn clause(&self, bit: u32, c: &SupervisorConfig) -> String {
        use drivers::BoardFaults as B;
        let board = B::from_bits(self.board);
        match bit {
            fault::SENSOR if board.intersects(B::ENCODER.union(B::LOAD_CELLS)) => format!(
                "sensor failure: the DAQ board reported its {} failed",
                board.intersection(B::ENCODER.union(B::LOAD_CELLS))
            ),
            fault::OUTPUT if board.intersects(B::BRIDGE) => {
                "output failure: the DAQ board's bridge opened on overcurrent (its current limit)"
                    .to_owned()
            }
            fault::OUTPUT if board.intersects(B::WATCHDOG) => {
                "output failure: the DAQ board's watchdog opened the bridge (no fresh command within driver.watchdog_ms)"
                    .to_owned()
            }
            fault::BOARD if board.intersects(B::SAMPLING) && !board.intersects(B::PROTOCOL) => {
                "the DAQ board's samples broke the protocol: their seq went back without a hello (a board reset?), jumped further than the board's clock allows, or came faster than its hello's sample rate (docs/protocol.md, H9)"
                    .to_owned()
            }
            fault::BOARD => {
                "the DAQ board reported a fault of the protocol, or a code this daemon does not know"
                    .to_owned()
            }
            fault::ANGLE => format!(
                "angle limit: |q| = {:.1} deg; limit supervisor.q_limit_deg = {}",
                self.q.abs().to_degrees(),
                c.q_limit_deg
            ),
            fault::RATE => format!(
                "rate limit: |qd| = {:.2} rad/s; limit supervisor.qd_limit = {}",
                self.qd.abs(),
                c.qd_limit
            ),
            fault::NON_FINITE => "a computed value was not finite (NaN or infinity)".to_owned(),
            fault::SENSOR => format!(
                "sensor failure: {} reads failed in a row; limit supervisor.sensor_fail_ticks = {}",
                self.sensor_fails, c.sensor_fail_ticks
            ),
            fault::TIMING => format!(
                "timing fault: {} deadlines missed in a row, the longest stall {:.1} ms; limit supervisor.timing_fault_ticks = {}",
                self.misses,
                self.longest_stall_ns as f64 * 1e-6,
                c.timing_fault_ticks
            ),
            fault::OUTPUT => {
                "output failure: the driver could not set the voltage, and switched the output off"
                    .to_owned()
            }
            fault::ZMP => format!(
                "ZMP outside the support: {} ticks in a row; limit supervisor.zmp_ticks = {}",
                self.zmp_ticks, c.zmp_ticks
            ),
            fault::CONTROL => "the controller refused a tick (see the events)".to_owned(),
            _ => format!("fault bit {bit:#x}"),
        }
    }

    /// What the operator does next, given the angle now and whether the
    /// rig is the simulated one.
    pub fn way_out(q_now: f64, limits: &SupervisorConfig, simulated: bool) -> String {
        let upright = q_now.is_finite() && q_now.abs() <= limits.arm_window_deg.to_radians();
        let clear = "output off; to go on: daqctl clear-fault, then daqctl arm";
        match (upright, simulated) {
            (true, _) => clear.to_owned(),
            (false, true) => format!(
                "{clear}; the simulated body lies at {:.0} deg: daqctl stand-up first; {ZERO_ENCODER}",
                q_now.to_degrees()
            ),
            (false, false) => format!(
                "{clear}; the body lies at {:.0} deg: stand it up by hand first (arm takes |q| <= supervisor.arm_window_deg = {}); {ZERO_ENCODER}",
                q_now.to_degrees(),
                limits.arm_window_deg
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_clause_names_its_figure_and_key() {
        let c = SupervisorConfig::default();
        let cause = TripCause {
            bits: fault::ANGLE | fault::RATE | fault::SENSOR | fault::ZMP,
            q: -0.7,
            qd: 3.25,
            sensor_fails: 50,
            zmp_ticks: 20,
            ..TripCause::default()
        };
        let text = cause.explain(&c);
        assert_eq!(
            text,
            format!(
                "angle limit: |q| = 40.1 deg; limit supervisor.q_limit_deg = {}; rate limit: |qd| = 3.25 rad/s; limit supervisor.qd_limit = {}; sensor failure: 50 reads failed in a row; limit supervisor.sensor_fail_ticks = {}; ZMP outside the support: 20 ticks in a row; limit supervisor.zmp_ticks = {}",
                c.q_limit_deg, c.qd_limit, c.sensor_fail_ticks, c.zmp_ticks
            )
        );
        assert_eq!(TripCause::default().explain(&c), "no fault");
    }

    #[test]
    fn a_board_fault_names_the_boards_cause() {
        use drivers::BoardFaults as B;
        let c = SupervisorConfig::default();
        let cause = |bits, board: B| TripCause {
            bits,
            board: board.bits(),
            ..TripCause::default()
        };
        assert_eq!(
            cause(fault::OUTPUT, B::BRIDGE).explain(&c),
            "output failure: the DAQ board's bridge opened on overcurrent (its current limit)"
        );
        assert!(
            cause(fault::OUTPUT, B::WATCHDOG)
                .explain(&c)
                .contains("the DAQ board's watchdog opened the bridge")
        );
        assert_eq!(
            cause(fault::SENSOR, B::ENCODER).explain(&c),
            "sensor failure: the DAQ board reported its encoder failed"
        );
        assert!(
            cause(fault::OUTPUT, B::NONE)
                .explain(&c)
                .contains("the driver could not set the voltage, and switched the output off")
        );
    }

    #[test]
    fn the_way_out_says_to_stand_the_body_up_when_it_is_down() {
        let c = SupervisorConfig::default();
        assert_eq!(
            TripCause::way_out(0.01, &c, true),
            "output off; to go on: daqctl clear-fault, then daqctl arm"
        );
        assert!(
            TripCause::way_out(1.57, &c, true).contains("lies at 90 deg: daqctl stand-up first; ")
        );
        // After an encoder glitch the angle reads off while the body stands.
        for simulated in [true, false] {
            assert!(
                TripCause::way_out(0.5, &c, simulated).ends_with(
                    "if it then stands but the angle still reads off (an encoder glitch), daqctl zero-encoder before arm"
                )
            );
        }
        assert!(TripCause::way_out(-1.57, &c, false).contains("stand it up by hand first"));
    }
}
