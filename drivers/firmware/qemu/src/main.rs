//! The DAQ board's firmware for QEMU's lm3s6965evb (Cortex-M3): the board
//! logic of docs/protocol.md (`daq-board`) on UART0, SysTick as its 1 kHz
//! sample clock with the core in WFI between, and a simulated rig
//! ([`rig::Rig`], the paper's Eq. 12 plant) in place of the encoder, the
//! four load cells and the H-bridge. `tests/tests/qemu_board.rs` runs it
//! under `qemu-system-arm -M lm3s6965evb -serial pty` and drives it with
//! daqd; `drivers/firmware/build.sh` builds it.
#![no_std]
#![no_main]

mod clock;
mod hardware;
mod rig;
mod uart;

use cortex_m_rt::{entry, exception};
use daq_board::{Board, BoardConfig};

/// What this board announces: the id is the emulated part's number.
const CONFIG: BoardConfig = BoardConfig {
    board_id: 0x0006_5965,
    sample_rate_hz: clock::RATE_HZ as u16,
    pwm_max: 4095,
    protocol_version: daq_board::protocol::PROTOCOL_VERSION,
    watchdog_min_ms: 1,
    watchdog_max_ms: 100,
    // The simulated motor's stall current at 24 V is 1.6 A; balancing
    // takes 0.1-0.3 A.
    current_limit_ma: Some(1500),
    adc_bits: 16,
};

#[entry]
fn main() -> ! {
    let Some(mut core) = cortex_m::Peripherals::take() else {
        unreachable!("the entry point runs once")
    };
    let Ok(mut board) = Board::new(CONFIG) else {
        unreachable!("CONFIG passes BoardConfig::check")
    };
    let mut wire = hardware::Wire::new(uart::Uart0::init());
    let clock = clock::SampleClock::start(core.SYST);
    let mut hw = hardware::SimulatedRig::new(rig::Rig::new(), clock, CONFIG.pwm_max);
    // SAFETY: unmasking UART0's interrupt, whose handler only fills the
    // receive ring, breaks no critical section (there is none).
    unsafe { cortex_m::peripheral::NVIC::unmask(uart::Irq) };
    core.SCB.clear_sleepdeep();
    let mut bytes = [0u8; 64];
    loop {
        // Sleep unless a tick or a byte came since the last look; with
        // the interrupts masked, one that comes now still wakes the WFI
        // and runs when they are unmasked.
        cortex_m::interrupt::free(|_| {
            if !hw.is_due() && !wire.has_bytes() {
                cortex_m::asm::wfi();
            }
        });
        loop {
            let n = wire.receive(&mut bytes);
            if n == 0 {
                break;
            }
            board.on_bytes(&bytes[..n], &mut hw, &mut wire);
        }
        if wire.take_session() {
            hw.stand_up();
        }
        for _ in 0..hw.take_periods() {
            hw.advance_period();
            board.period(&mut hw, &mut wire);
        }
    }
}

#[exception]
fn SysTick() {
    clock::on_tick();
}

#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    if irqn == uart::IRQ as i16 {
        uart::on_interrupt();
    }
}

/// A panic stops the core: the simulated bridge stops with it (no
/// period runs, so the rig is frozen and nothing is sent; the host's
/// missing samples latch its fault). The Pico build opens its real bridge
/// here.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    cortex_m::interrupt::disable();
    loop {
        cortex_m::asm::wfi();
    }
}
