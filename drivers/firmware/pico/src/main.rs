//! The DAQ board's firmware for a Raspberry Pi Pico (RP2040): the board
//! logic of docs/protocol.md (`daq-board`) on USB CDC-ACM (usb-device and
//! usbd-serial, the ids systemd/99-daq-board.rules names), the encoder
//! counted by PIO ([`quadrature`]), the four bridges by an ADS131M04 on
//! SPI0 ([`ads131m04`]), a VNH5019-class H-bridge ([`bridge`]) with its
//! current sense on ADC0, and the RP2040's 1 MHz timer as the sample
//! clock. Pins and parts: docs/board.md. Built by
//! drivers/firmware/build.sh; UNTESTED ON HARDWARE: the same board logic
//! runs tested on the host and under QEMU (tests/tests/qemu_board.rs).
#![no_std]
#![no_main]

mod ads131m04;
mod bridge;
mod quadrature;

use daq_board::protocol::Message;
use daq_board::{
    Board, BoardConfig, CellAdc, Clock, CurrentSense, HBridge, Outbox, Quadrature, SensorFailed,
};
use embedded_hal::digital::OutputPin;
use embedded_hal_0_2::adc::OneShot;
use rp2040_hal::adc::{Adc, AdcPin};
use rp2040_hal::fugit::{ExtU32, RateExtU32};
use rp2040_hal::gpio::{FunctionPio0, FunctionSpi, PullUp};
use rp2040_hal::pio::PIOExt;
use rp2040_hal::{Clock as _, Sio, Timer, Watchdog, pac};
use usb_device::bus::UsbBusAllocator;
use usb_device::device::{StringDescriptors, UsbDeviceBuilder, UsbVidPid};
use usbd_serial::SerialPort;

/// The second-stage boot loader for the Pico's W25Q080 flash.
#[unsafe(link_section = ".boot2")]
#[used]
pub static BOOT2_FIRMWARE: [u8; 256] = rp2040_boot2::BOOT_LOADER_W25Q080;

/// The Pico's crystal, Hz.
const XOSC_HZ: u32 = 12_000_000;
/// The USB ids: Van Ooijen Technische Informatica's 16c0:27dd, shared by
/// CDC-ACM devices that are told apart by their strings
/// (systemd/99-daq-board.rules matches the product string too).
const USB_VID_PID: UsbVidPid = UsbVidPid(0x16c0, 0x27dd);
/// The GPIO of the H-bridge's enable (opened by the panic handler).
const BRIDGE_ENABLE_PIN: u32 = 9;
/// mA per ADC count on the current sense: 3.3 V / 4096 counts over
/// 140 mV/A (Pololu's VNH5019 carrier).
const MA_PER_COUNT: f32 = 3300.0 / 4096.0 / 0.140;

/// What this board announces (`board_id`: set each board's own serial).
const CONFIG: BoardConfig = BoardConfig {
    board_id: 0x2040_0001,
    sample_rate_hz: 1000,
    pwm_max: 4095,
    protocol_version: daq_board::protocol::PROTOCOL_VERSION,
    watchdog_min_ms: 1,
    watchdog_max_ms: 100,
    // The Pittman 24 V motor (14.7 ohm) stalls at 1.6 A; balancing takes
    // 0.1-0.3 A.
    current_limit_ma: Some(1500),
    adc_bits: 16,
};

/// The board's parts, as the board logic's `Hal`.
struct Parts<Q, C, H, S> {
    encoder: Q,
    cells: C,
    bridge: H,
    sense: S,
    timer: Timer,
}

impl<Q: Quadrature, C, H, S> Quadrature for Parts<Q, C, H, S> {
    fn count(&mut self) -> Result<i32, SensorFailed> {
        self.encoder.count()
    }
}

impl<Q, C: CellAdc, H, S> CellAdc for Parts<Q, C, H, S> {
    fn read(&mut self, raw: &mut [i32; 4]) -> Result<(), SensorFailed> {
        self.cells.read(raw)
    }
}

impl<Q, C, H: HBridge, S> HBridge for Parts<Q, C, H, S> {
    fn drive(&mut self, duty: i16) {
        self.bridge.drive(duty);
    }
    fn open(&mut self) {
        self.bridge.open();
    }
}

impl<Q, C, H, S: FnMut() -> u16> CurrentSense for Parts<Q, C, H, S> {
    fn current_ma(&mut self) -> u32 {
        ((self.sense)() as f32 * MA_PER_COUNT) as u32
    }
}

impl<Q, C, H, S> Clock for Parts<Q, C, H, S> {
    fn now_us(&mut self) -> u32 {
        self.timer.get_counter_low()
    }
}

/// The USB serial port as the board's outbox.
struct UsbWire<'a, 'b, B: usb_device::bus::UsbBus>(&'a mut SerialPort<'b, B>);

impl<B: usb_device::bus::UsbBus> Outbox for UsbWire<'_, '_, B> {
    /// Writes the frame into usbd-serial's buffer; false when it is full
    /// (the host not reading). A frame cut short there fails its CRC on
    /// the host and is discarded with the one after it.
    fn send(&mut self, _message: &Message, frame: &[u8]) -> bool {
        let mut at = 0;
        while at < frame.len() {
            match self.0.write(&frame[at..]) {
                Ok(n) if n > 0 => at += n,
                _ => return false,
            }
        }
        true
    }
}

#[rp2040_hal::entry]
fn main() -> ! {
    let Some(mut pac) = pac::Peripherals::take() else {
        unreachable!("the entry point runs once")
    };
    let mut watchdog = Watchdog::new(pac.WATCHDOG);
    let Ok(clocks) = rp2040_hal::clocks::init_clocks_and_plls(
        XOSC_HZ,
        pac.XOSC,
        pac.CLOCKS,
        pac.PLL_SYS,
        pac.PLL_USB,
        &mut pac.RESETS,
        &mut watchdog,
    ) else {
        panic!("the clocks did not start")
    };
    let sio = Sio::new(pac.SIO);
    let pins = rp2040_hal::gpio::Pins::new(
        pac.IO_BANK0,
        pac.PADS_BANK0,
        sio.gpio_bank0,
        &mut pac.RESETS,
    );

    // The bridge first, opened: GP6 PWM (slice 3 A, 125 MHz / 2 / 4096 =
    // 15.3 kHz), GP7 INA, GP8 INB, GP9 enable.
    let slices = rp2040_hal::pwm::Slices::new(pac.PWM, &mut pac.RESETS);
    let mut pwm = slices.pwm3;
    pwm.set_div_int(2);
    pwm.set_top(CONFIG.pwm_max);
    pwm.enable();
    let mut channel = pwm.channel_a;
    let _pwm_pin = channel.output_to(pins.gpio6);
    let bridge = bridge::Vnh5019::new(
        channel,
        pins.gpio7.into_push_pull_output(),
        pins.gpio8.into_push_pull_output(),
        pins.gpio9.into_push_pull_output(),
    );

    // The encoder: A on GP2, B on GP3, counted by PIO0's state machine 0.
    let (mut pio0, sm0, _, _, _) = pac.PIO0.split(&mut pac.RESETS);
    let _a = pins
        .gpio2
        .into_function::<FunctionPio0>()
        .into_pull_type::<PullUp>();
    let _b = pins
        .gpio3
        .into_function::<FunctionPio0>()
        .into_pull_type::<PullUp>();
    let encoder = quadrature::PioQuadrature::start(&mut pio0, sm0, 2);

    // The ADC: SPI0 on GP16 (MISO, its DOUT), GP18 (SCK), GP19 (MOSI,
    // its DIN), chip select GP17, DRDY GP20, SYNC/RESET GP21 held high.
    let mut sync_reset = pins.gpio21.into_push_pull_output();
    let _ = sync_reset.set_high();
    let spi_pins = (
        pins.gpio19.into_function::<FunctionSpi>(),
        pins.gpio16.into_function::<FunctionSpi>(),
        pins.gpio18.into_function::<FunctionSpi>(),
    );
    let spi = rp2040_hal::spi::Spi::<_, _, _, 8>::new(pac.SPI0, spi_pins).init(
        &mut pac.RESETS,
        clocks.peripheral_clock.freq(),
        8.MHz(),
        embedded_hal::spi::MODE_1,
    );
    let mut chip_select = pins.gpio17.into_push_pull_output();
    let _ = chip_select.set_high();
    let cells = ads131m04::Ads131m04::new(spi, chip_select, pins.gpio20.into_pull_up_input());

    // The bridge's current sense on GP26 (ADC0).
    let mut adc = Adc::new(pac.ADC, &mut pac.RESETS);
    let Ok(mut sense_pin) = AdcPin::new(pins.gpio26.into_floating_input()) else {
        unreachable!("GP26 is ADC0")
    };
    let sense = move || -> u16 {
        OneShot::<Adc, u16, _>::read(&mut adc, &mut sense_pin).unwrap_or(u16::MAX)
    };

    let timer = Timer::new(pac.TIMER, &mut pac.RESETS, &clocks);
    let mut parts = Parts {
        encoder,
        cells,
        bridge,
        sense,
        timer,
    };

    let usb_bus = UsbBusAllocator::new(rp2040_hal::usb::UsbBus::new(
        pac.USBCTRL_REGS,
        pac.USBCTRL_DPRAM,
        clocks.usb_clock,
        true,
        &mut pac.RESETS,
    ));
    let mut serial = SerialPort::new(&usb_bus);
    let Ok(builder) =
        UsbDeviceBuilder::new(&usb_bus, USB_VID_PID).strings(&[StringDescriptors::default()
            .manufacturer("balance-rig")
            .product("DAQ board")
            .serial_number("2040-0001")])
    else {
        unreachable!("one language's strings")
    };
    let mut usb = builder.device_class(usbd_serial::USB_CLASS_CDC).build();

    let Ok(mut board) = Board::new(CONFIG) else {
        unreachable!("CONFIG passes BoardConfig::check")
    };
    // The RP2040's own watchdog: a firmware that hangs resets the chip,
    // which leaves the bridge's enable pin to its pull-down (open).
    watchdog.start(50_000.micros());
    run(&mut board, &mut parts, &mut usb, &mut serial, &mut watchdog)
}

/// The main loop: USB polled as fast as the core goes, one period per
/// millisecond of the timer (late periods caught up one after another).
fn run<B: usb_device::bus::UsbBus>(
    board: &mut Board,
    parts: &mut (impl daq_board::Hal + ClockLow),
    usb: &mut usb_device::device::UsbDevice<'_, B>,
    serial: &mut SerialPort<'_, B>,
    watchdog: &mut Watchdog,
) -> ! {
    let period_us = 1_000_000 / u32::from(CONFIG.sample_rate_hz);
    let mut next = parts.now_low().wrapping_add(period_us);
    let mut bytes = [0u8; 64];
    loop {
        watchdog.feed();
        if usb.poll(&mut [&mut *serial])
            && let Ok(n) = serial.read(&mut bytes)
        {
            board.on_bytes(&bytes[..n], parts, &mut UsbWire(&mut *serial));
        }
        if parts.now_low().wrapping_sub(next) as i32 >= 0 {
            next = next.wrapping_add(period_us);
            board.period(parts, &mut UsbWire(&mut *serial));
        }
    }
}

/// The timer's low word, for the loop's deadline.
trait ClockLow {
    fn now_low(&self) -> u32;
}

impl<Q, C, H, S> ClockLow for Parts<Q, C, H, S> {
    fn now_low(&self) -> u32 {
        self.timer.get_counter_low()
    }
}

/// A panic opens the bridge (its enable low through SIO's GPIO_OUT_CLR)
/// and stops; the RP2040's watchdog, no longer fed, then resets the chip.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // SAFETY: a write to SIO's GPIO_OUT_CLR register clears only the
    // enable pin's output, which is an SIO output (set up before any
    // panic can drive the bridge).
    unsafe { core::ptr::write_volatile(0xd000_0018 as *mut u32, 1 << BRIDGE_ENABLE_PIN) };
    loop {
        cortex_m::asm::nop();
    }
}
