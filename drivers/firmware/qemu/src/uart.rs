//! UART0 of the LM3S6965 (a PL011), the board's wire: received bytes go
//! into a ring by the UART's interrupt, so that the core can sleep in WFI
//! and wake for a byte as well as for the sample clock; sent bytes go
//! straight to the data register (QEMU's UART never fills its FIFO).

use core::sync::atomic::{AtomicUsize, Ordering};

const BASE: usize = 0x4000_C000;
const DR: usize = BASE;
const FR: usize = BASE + 0x018;
const IBRD: usize = BASE + 0x024;
const FBRD: usize = BASE + 0x028;
const LCRH: usize = BASE + 0x02C;
const CTL: usize = BASE + 0x030;
const IM: usize = BASE + 0x038;
const ICR: usize = BASE + 0x044;
/// The flag register's "receive FIFO empty" and "transmit FIFO full".
const FR_RXFE: u32 = 1 << 4;
const FR_TXFF: u32 = 1 << 5;
/// The receive and receive-timeout interrupts.
const INT_RX: u32 = (1 << 4) | (1 << 6);
/// UART0's interrupt number on the LM3S6965.
pub const IRQ: u16 = 5;

/// UART0's interrupt, for the NVIC.
#[derive(Clone, Copy)]
pub struct Irq;

// SAFETY: 5 is UART0's interrupt line on the LM3S6965.
unsafe impl cortex_m::interrupt::InterruptNumber for Irq {
    fn number(self) -> u16 {
        IRQ
    }
}

fn read(reg: usize) -> u32 {
    // SAFETY: `reg` is one of UART0's memory-mapped registers above.
    unsafe { core::ptr::read_volatile(reg as *const u32) }
}

fn write(reg: usize, value: u32) {
    // SAFETY: `reg` is one of UART0's memory-mapped registers above.
    unsafe { core::ptr::write_volatile(reg as *mut u32, value) }
}

/// Ring size for received bytes: 16 ms of COMMANDs at 1 kHz.
const RING: usize = 256;

/// The received bytes, filled by [`on_interrupt`] and drained by
/// [`Rx::pop`]: one producer, one consumer.
struct Ring {
    bytes: [core::cell::UnsafeCell<u8>; RING],
    head: AtomicUsize,
    tail: AtomicUsize,
}

// SAFETY: a slot is written only by the interrupt (before it publishes
// `head`) and read only by the main loop (after it sees `head`, before it
// publishes `tail`).
unsafe impl Sync for Ring {}

static RX: Ring = Ring {
    bytes: [const { core::cell::UnsafeCell::new(0) }; RING],
    head: AtomicUsize::new(0),
    tail: AtomicUsize::new(0),
};

/// UART0's interrupt: moves every received byte into the ring.
pub fn on_interrupt() {
    write(ICR, INT_RX);
    while read(FR) & FR_RXFE == 0 {
        let byte = read(DR) as u8;
        let head = RX.head.load(Ordering::Relaxed);
        if head.wrapping_sub(RX.tail.load(Ordering::Acquire)) >= RING {
            // The main loop fell behind by a whole ring: the byte is lost,
            // and the frame it belonged to fails its CRC (discarded, B5).
            continue;
        }
        // SAFETY: the slot at `head` is not visible to the reader yet.
        unsafe { *RX.bytes[head % RING].get() = byte };
        RX.head.store(head.wrapping_add(1), Ordering::Release);
    }
}

/// UART0, configured: 8N1 with FIFOs, receive interrupts on.
pub struct Uart0(());

impl Uart0 {
    /// Configures UART0 (the baud rate is QEMU's to ignore; 921 600 baud
    /// at the 12.5 MHz clock is set all the same) and unmasks its receive
    /// interrupts. Call once.
    pub fn init() -> Self {
        write(CTL, 0);
        // 12.5 MHz / (16 x 921 600) = 0.848: integer 0, fraction 54/64.
        write(IBRD, 0);
        write(FBRD, 54);
        // 8 data bits, FIFOs on.
        write(LCRH, (0b11 << 5) | (1 << 4));
        write(IM, INT_RX);
        // UART enable, transmit and receive enable.
        write(CTL, (1 << 0) | (1 << 8) | (1 << 9));
        Uart0(())
    }

    /// Whether received bytes wait in the ring.
    pub fn has_bytes(&self) -> bool {
        RX.tail.load(Ordering::Relaxed) != RX.head.load(Ordering::Acquire)
    }

    /// The next received byte, if any.
    pub fn pop(&mut self) -> Option<u8> {
        let tail = RX.tail.load(Ordering::Relaxed);
        if tail == RX.head.load(Ordering::Acquire) {
            return None;
        }
        // SAFETY: the slot at `tail` was published by the interrupt.
        let byte = unsafe { *RX.bytes[tail % RING].get() };
        RX.tail.store(tail.wrapping_add(1), Ordering::Release);
        Some(byte)
    }

    /// Sends `bytes`, waiting while the transmit FIFO is full.
    pub fn send(&mut self, bytes: &[u8]) {
        for &b in bytes {
            while read(FR) & FR_TXFF != 0 {}
            write(DR, u32::from(b));
        }
    }
}
