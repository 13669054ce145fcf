//! The TI ADS131M04: four simultaneous 24-bit delta-sigma channels with
//! a PGA, one per strain-gauge bridge, on SPI (mode 1). Run at 1 kSPS:
//! CLKIN 8.192 MHz from its own oscillator, high-resolution mode
//! (f_MOD = 4.096 MHz), OSR 4096; the four bridges' outputs on AIN0-3
//! at a PGA gain of 128 (+-9.4 mV full scale: a 2 mV/V bridge excited
//! at 3.3 V spans +-6.6 mV). The ADC converts on its own clock; the
//! board reads the newest conversion each sample period, when DRDY says
//! one is ready. UNTESTED ON HARDWARE (datasheet SBAS890).
//!
//! Each SPI frame is six 24-bit words: the command (NULL to read) and
//! its data out, STATUS and the four channels back, then the CRC word.

use daq_board::{CellAdc, SensorFailed};
use embedded_hal::digital::{InputPin, OutputPin};
use embedded_hal::spi::SpiBus;

/// Words per frame (command, 4 channels, CRC) and bytes per word.
const WORDS: usize = 6;
const WORD: usize = 3;
/// Commands (datasheet 8.5.1).
const NULL: u16 = 0x0000;
const UNLOCK: u16 = 0x0655;
/// WREG of one register at `addr`: 011a aaaa annn nnnn with n = 0.
const fn wreg(addr: u16) -> u16 {
    0x6000 | (addr << 7)
}
/// CLOCK: all four channels on, OSR 4096, high-resolution power mode.
const CLOCK: (u16, u16) = (0x03, 0x0F00 | (0b101 << 2) | 0b10);
/// GAIN1: PGA gain 128 on all four channels.
const GAIN1: (u16, u16) = (0x04, 0x7777);
/// Consecutive periods without a new conversion that mean the ADC is
/// gone (it converts every 1 ms: 5 is no clock beat).
const STALE_LIMIT: u8 = 5;

/// The ADC on its SPI bus, chip select and data-ready pin.
pub struct Ads131m04<S, C, D> {
    spi: S,
    cs: C,
    drdy: D,
    last: [i32; 4],
    stale: u8,
}

impl<S: SpiBus, C: OutputPin, D: InputPin> Ads131m04<S, C, D> {
    /// Configures the ADC (clock, OSR, gain). `spi` must run in mode 1
    /// at up to 25 MHz; the ADC must be out of reset (SYNC/RESET high).
    pub fn new(spi: S, cs: C, drdy: D) -> Self {
        let mut adc = Self {
            spi,
            cs,
            drdy,
            last: [0; 4],
            stale: 0,
        };
        adc.command(UNLOCK, 0);
        for (addr, value) in [CLOCK, GAIN1] {
            adc.command(wreg(addr), value);
        }
        adc
    }

    /// One frame: `command` and `data` out; the four channels back
    /// (the response to the previous frame's command), or None when the
    /// bus failed.
    fn command(&mut self, command: u16, data: u16) -> Option<[i32; 4]> {
        let mut frame = [0u8; WORDS * WORD];
        frame[..2].copy_from_slice(&command.to_be_bytes());
        frame[WORD..WORD + 2].copy_from_slice(&data.to_be_bytes());
        let _ = self.cs.set_low();
        let ok = self.spi.transfer_in_place(&mut frame).is_ok() && self.spi.flush().is_ok();
        let _ = self.cs.set_high();
        if !ok {
            return None;
        }
        let mut channels = [0i32; 4];
        for (i, c) in channels.iter_mut().enumerate() {
            let w = &frame[(i + 1) * WORD..(i + 2) * WORD];
            // 24-bit two's complement, sign-extended.
            *c = i32::from_be_bytes([w[0], w[1], w[2], 0]) >> 8;
        }
        Some(channels)
    }
}

impl<S: SpiBus, C: OutputPin, D: InputPin> CellAdc for Ads131m04<S, C, D> {
    /// The newest conversion as 16-bit counts (the 24-bit result's top
    /// 16 bits: the protocol's ADC is 16-bit); the previous one again
    /// when no new one is ready yet (the ADC's clock and the board's
    /// beat), a failure after [`STALE_LIMIT`] periods without one.
    fn read(&mut self, raw: &mut [i32; 4]) -> Result<(), SensorFailed> {
        if self.drdy.is_low().unwrap_or(false) {
            let channels = self.command(NULL, 0).ok_or(SensorFailed)?;
            self.last = channels.map(|c| c >> 8);
            self.stale = 0;
        } else {
            self.stale = self.stale.saturating_add(1);
            if self.stale >= STALE_LIMIT {
                return Err(SensorFailed);
            }
        }
        *raw = self.last;
        Ok(())
    }
}
