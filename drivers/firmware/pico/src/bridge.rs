//! A VNH5019-class H-bridge (e.g. Pololu's carrier, item 1451): PWM on
//! its PWM input, the direction on INA and INB, and its enable (EN/DIAG,
//! both halves tied) driven low to open it; its CS output (about
//! 140 mV/A on Pololu's carrier) read by the RP2040's ADC for the
//! current limit. UNTESTED ON HARDWARE.
//!
//! Open: EN low, both outputs off (no current, the motor coasts).
//! Duty 0 while enabled: INA = INB = 0, both low sides on: the armature
//! shorted at 0 V, as docs/protocol.md's "Duty" says.

use daq_board::HBridge;
use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;

/// The bridge's pins.
pub struct Vnh5019<P, A, B, E> {
    pwm: P,
    ina: A,
    inb: B,
    enable: E,
}

impl<P: SetDutyCycle, A: OutputPin, B: OutputPin, E: OutputPin> Vnh5019<P, A, B, E> {
    /// The bridge, opened at once.
    pub fn new(pwm: P, ina: A, inb: B, enable: E) -> Self {
        let mut bridge = Self {
            pwm,
            ina,
            inb,
            enable,
        };
        bridge.open();
        bridge
    }
}

impl<P: SetDutyCycle, A: OutputPin, B: OutputPin, E: OutputPin> HBridge for Vnh5019<P, A, B, E> {
    fn drive(&mut self, duty: i16) {
        // GPIO writes on the RP2040 cannot fail (Infallible).
        let _ = self.ina.set_state((duty > 0).into());
        let _ = self.inb.set_state((duty < 0).into());
        let _ = self.pwm.set_duty_cycle(duty.unsigned_abs());
        let _ = self.enable.set_high();
    }

    fn open(&mut self) {
        let _ = self.enable.set_low();
        let _ = self.pwm.set_duty_cycle(0);
        let _ = self.ina.set_low();
        let _ = self.inb.set_low();
    }
}
