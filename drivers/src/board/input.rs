//! What the host sends, acted on as it comes: HOST_HELLO, COMMAND,
//! CLEAR_FAULT (docs/protocol.md B1-B3, B5, B7).

use super::hal::{Event, HBridge, Outbox};
use super::state::Board;
use crate::CELL_COUNT;
use crate::protocol::{BoardHello, Command, HostHello, Message, fault_code, feeds_watchdog};

impl Board {
    /// Bytes from the host, any bytes at all, acted on at once (as a UART
    /// interrupt would): each whole valid frame is obeyed, anything else
    /// discarded up to the next 0x00 ([`Event::Rejected`]). A frame cut
    /// short waits for its end; a hello discards it.
    pub fn on_bytes(&mut self, bytes: &[u8], bridge: &mut impl HBridge, out: &mut impl Outbox) {
        for &byte in bytes {
            match self.decoder.push(byte) {
                Some(Ok(message)) => self.on_message(message, bridge, out),
                Some(Err(_)) => out.event(Event::Rejected),
                None => {}
            }
        }
    }

    /// One decoded frame from the host.
    pub fn on_message(
        &mut self,
        message: Message,
        bridge: &mut impl HBridge,
        out: &mut impl Outbox,
    ) {
        match message {
            Message::HostHello(h) => self.on_hello(h, bridge, out),
            Message::Command(c) => self.on_command(c, bridge, out),
            Message::ClearFault => self.on_clear_fault(out),
            // The board's own kinds, from a host: nothing to obey.
            Message::BoardHello(_) | Message::Sample(_) | Message::Fault(_) => {}
        }
    }

    /// B1-B3: every HOST_HELLO is answered and ends the session before it;
    /// one of the board's version starts the next, any other is refused.
    fn on_hello(&mut self, h: HostHello, bridge: &mut impl HBridge, out: &mut impl Outbox) {
        let watchdog_ms = self.config.applied_watchdog_ms(h.watchdog_ms);
        let hello = BoardHello {
            protocol_version: self.config.protocol_version,
            board_id: self.config.board_id,
            sample_rate_hz: self.config.sample_rate_hz,
            channels: CELL_COUNT as u8,
            pwm_max: self.config.pwm_max,
            watchdog_ms,
        };
        self.send(&Message::BoardHello(hello), out);
        self.open_bridge(bridge, out);
        self.session = false;
        self.newest = None;
        if h.protocol_version != self.config.protocol_version {
            self.report(fault_code::VERSION, u32::from(h.protocol_version), out);
            out.event(Event::VersionRefused {
                host_version: h.protocol_version,
            });
            return;
        }
        self.session = true;
        self.seq = 0;
        self.watchdog_ms = watchdog_ms;
        self.watchdog_periods = self.config.watchdog_periods(watchdog_ms);
        self.unsent = false;
        // A sensor failure that lasts is reported again with the session's
        // first sample (a new host has not heard it).
        self.sensor_reported = None;
        out.event(Event::Session {
            host_version: h.protocol_version,
            watchdog_ms,
        });
    }

    /// B5: `enable = 0` opens the bridge from any COMMAND; only a fresh
    /// one drives (with nothing latched) or feeds the watchdog.
    fn on_command(&mut self, c: Command, bridge: &mut impl HBridge, out: &mut impl Outbox) {
        let fresh = self.session && feeds_watchdog(self.newest, c.answers_seq);
        out.event(Event::Command {
            answers_seq: c.answers_seq,
            fresh,
        });
        if !c.enable {
            self.open_bridge(bridge, out);
            return;
        }
        if !fresh || self.trips != 0 {
            return;
        }
        self.last_fed = self.periods;
        let full = self.config.pwm_max as i16;
        self.duty = c.duty.clamp(-full, full);
        bridge.drive(self.duty);
        if !self.driving {
            self.driving = true;
            out.event(Event::OutputEnabled);
        }
    }

    /// B7: clears both trips; does not drive, does not start the watchdog.
    fn on_clear_fault(&mut self, out: &mut impl Outbox) {
        let cleared = self.trips != 0;
        self.trips = 0;
        // A sensor that still fails is reported again with the next sample.
        self.sensor_reported = None;
        out.event(Event::ClearFault { cleared });
    }
}
