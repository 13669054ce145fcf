//! The encoder's x4 quadrature count in a PIO state machine: it samples
//! A and B (two consecutive pins) at the system clock's pace, looks the
//! change up in a 16-entry jump table at the program's start (old state,
//! new state) and counts in its X register, up or down; it pushes X after
//! every look, dropping pushes while the FIFO is full. The CPU drains the
//! FIFO and takes the next push: the count of well under a microsecond
//! ago. No edge is lost to the CPU's load. UNTESTED ON HARDWARE.
//!
//! State = B << 1 | A. Forward (A leads B) runs 0, 1, 3, 2, 0: +1 each
//! step; the reverse -1; a jump of two states (an edge missed, which at
//! the PIO's rate means a fault in the wiring) counts nothing.

use daq_board::{Quadrature, SensorFailed};
use pio::{
    Assembler, InSource, JmpCondition, MovDestination, MovOperation, MovSource, OutDestination,
};
use rp2040_hal::pio::{
    PIO, PIOBuilder, PIOExt, Running, Rx, ShiftDirection, StateMachine, StateMachineIndex,
    UninitStateMachine, ValidStateMachine,
};

/// What a change from state `old` to `new` does (index `old << 2 | new`).
#[derive(Clone, Copy)]
enum Step {
    Up,
    Down,
    Same,
}

const TABLE: [Step; 16] = {
    use Step::{Down, Same, Up};
    [
        Same, Up, Down, Same, // from 0: to 0, 1, 2, 3 (3: a skipped state)
        Down, Same, Same, Up, // from 1
        Up, Same, Same, Down, // from 2
        Same, Down, Up, Same, // from 3
    ]
};

/// The PIO program: the jump table at address 0 (it is entered by
/// `mov pc, isr`), then the counting and the sampling: 29 instructions.
fn program() -> pio::Program<32> {
    let mut a = Assembler::<32>::new();
    let mut up = a.label();
    let mut down = a.label();
    let mut sample = a.label();
    let mut up_done = a.label();
    for step in TABLE {
        match step {
            Step::Up => a.jmp(JmpCondition::Always, &mut up),
            Step::Down => a.jmp(JmpCondition::Always, &mut down),
            Step::Same => a.jmp(JmpCondition::Always, &mut sample),
        }
    }
    // X + 1 as ~(~X - 1).
    a.bind(&mut up);
    a.mov(MovDestination::X, MovOperation::Invert, MovSource::X);
    a.jmp(JmpCondition::XDecNonZero, &mut up_done);
    a.bind(&mut up_done);
    a.mov(MovDestination::X, MovOperation::Invert, MovSource::X);
    a.jmp(JmpCondition::Always, &mut sample);
    // X - 1 (falls through to the sampling either way).
    a.bind(&mut down);
    a.jmp(JmpCondition::XDecNonZero, &mut sample);
    a.bind(&mut sample);
    // Report the count, then ISR = old state (Y) << 2 | pins, Y = new.
    a.mov(MovDestination::ISR, MovOperation::None, MovSource::X);
    a.push(false, false);
    a.mov(MovDestination::ISR, MovOperation::None, MovSource::NULL);
    a.r#in(InSource::Y, 2);
    a.r#in(InSource::PINS, 2);
    a.mov(MovDestination::OSR, MovOperation::None, MovSource::ISR);
    a.out(OutDestination::Y, 2);
    a.mov(MovDestination::PC, MovOperation::None, MovSource::ISR);
    let mut program = a.assemble_program();
    program.origin = Some(0);
    program
}

/// The running quadrature counter.
pub struct PioQuadrature<SM: ValidStateMachine> {
    _sm: StateMachine<SM, Running>,
    rx: Rx<SM>,
}

impl<P: PIOExt, I: StateMachineIndex> PioQuadrature<(P, I)> {
    /// Installs the program on `pio` and starts it on `sm`, reading pins
    /// `a_pin` (A) and `a_pin + 1` (B), which the caller has given to
    /// this PIO as inputs.
    pub fn start(pio: &mut PIO<P>, sm: UninitStateMachine<(P, I)>, a_pin: u8) -> Self {
        let Ok(installed) = pio.install(&program()) else {
            unreachable!("the PIO is empty and the program fits at its origin 0")
        };
        let (sm, rx, _tx) = PIOBuilder::from_installed_program(installed)
            .in_pin_base(a_pin)
            .in_shift_direction(ShiftDirection::Left)
            .out_shift_direction(ShiftDirection::Right)
            .autopush(false)
            .build(sm);
        Self {
            _sm: sm.start(),
            rx,
        }
    }
}

impl<SM: ValidStateMachine> Quadrature for PioQuadrature<SM> {
    fn count(&mut self) -> Result<i32, SensorFailed> {
        while self.rx.read().is_some() {}
        // The state machine pushes every few cycles: the next one is
        // fresh. None for 1000 polls means it stopped.
        for _ in 0..1000 {
            if let Some(x) = self.rx.read() {
                return Ok(x as i32);
            }
        }
        Err(SensorFailed)
    }
}
