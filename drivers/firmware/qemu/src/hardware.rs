//! The board logic's hardware traits on the QEMU board: the simulated rig
//! as encoder, cells, bridge and current sense, SysTick as the clock, and
//! UART0 as the outbox.

use daq_board::protocol::Message;
use daq_board::{CellAdc, Clock, CurrentSense, Event, HBridge, Outbox, Quadrature, SensorFailed};

use crate::clock::SampleClock;
use crate::rig::{Drive, Rig};
use crate::uart::Uart0;

/// The rig and the clock, as the board logic's `Hal`.
pub struct SimulatedRig {
    rig: Rig,
    clock: SampleClock,
    pwm_max: f64,
}

impl SimulatedRig {
    /// The rig, sampled on `clock`, its full duty `pwm_max`.
    pub fn new(rig: Rig, clock: SampleClock, pwm_max: u16) -> Self {
        Self {
            rig,
            clock,
            pwm_max: f64::from(pwm_max),
        }
    }

    /// Whether a sample period began and has not been taken.
    pub fn is_due(&self) -> bool {
        self.clock.is_due()
    }

    /// How many sample periods are due (see [`SampleClock::take_periods`]).
    pub fn take_periods(&mut self) -> u32 {
        self.clock.take_periods()
    }

    /// Integrates the rig over the period that just ended and moves the
    /// clock to the new period's instant.
    pub fn advance_period(&mut self) {
        self.rig.advance_period();
        self.clock.next_instant();
    }

    /// Stands the body up, held until the bridge drives (each session).
    pub fn stand_up(&mut self) {
        self.rig.stand_up();
    }
}

impl Quadrature for SimulatedRig {
    fn count(&mut self) -> Result<i32, SensorFailed> {
        Ok(self.rig.encoder())
    }
}

impl CellAdc for SimulatedRig {
    fn read(&mut self, raw: &mut [i32; 4]) -> Result<(), SensorFailed> {
        *raw = self.rig.cells();
        Ok(())
    }
}

impl HBridge for SimulatedRig {
    fn drive(&mut self, duty: i16) {
        self.rig
            .set_drive(Drive::Duty(f64::from(duty) / self.pwm_max));
    }

    fn open(&mut self) {
        self.rig.set_drive(Drive::Open);
    }
}

impl CurrentSense for SimulatedRig {
    fn current_ma(&mut self) -> u32 {
        libm::round(libm::fabs(self.rig.current_a()) * 1000.0) as u32
    }
}

impl Clock for SimulatedRig {
    fn now_us(&mut self) -> u32 {
        self.clock.now_us()
    }
}

/// UART0 as the board's outbox, noting each new session for the rig.
pub struct Wire {
    uart: Uart0,
    session: bool,
}

impl Wire {
    /// The wire on a configured UART0.
    pub fn new(uart: Uart0) -> Self {
        Self {
            uart,
            session: false,
        }
    }

    /// Moves received bytes into `buf`; how many.
    pub fn receive(&mut self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        while n < buf.len() {
            let Some(b) = self.uart.pop() else { break };
            buf[n] = b;
            n += 1;
        }
        n
    }

    /// Whether received bytes wait in the ring.
    pub fn has_bytes(&self) -> bool {
        self.uart.has_bytes()
    }

    /// Whether a session began since the last call.
    pub fn take_session(&mut self) -> bool {
        core::mem::take(&mut self.session)
    }
}

impl Outbox for Wire {
    fn send(&mut self, _message: &Message, frame: &[u8]) -> bool {
        self.uart.send(frame);
        true
    }

    fn event(&mut self, event: Event) {
        if matches!(event, Event::Session { .. }) {
            self.session = true;
        }
    }
}
