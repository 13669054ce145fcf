//! The fault bits (`TickState::faults`), one per kind of trip.

/// |q| beyond the angle limit.
pub const ANGLE: u32 = 1 << 0;
/// |qd| beyond the rate limit.
pub const RATE: u32 = 1 << 1;
/// A non-finite number in the state or the command.
pub const NON_FINITE: u32 = 1 << 2;
/// The encoder or the load cells failed to read for too many ticks.
pub const SENSOR: u32 = 1 << 3;
/// Too many overruns in a row, or device samples missing.
pub const TIMING: u32 = 1 << 4;
/// Writing the voltage failed.
pub const OUTPUT: u32 = 1 << 5;
/// The measured ZMP stayed outside the support polygon.
pub const ZMP: u32 = 1 << 6;
/// The controller refused (operational law out of its domain).
pub const CONTROL: u32 = 1 << 7;
/// The board reported a fault that is neither a sensor's nor the
/// output's: the protocol version refused in session, or a FAULT code
/// this daemon does not know.
pub const BOARD: u32 = 1 << 8;

/// Every bit with its name.
pub const NAMES: [(u32, &str); 9] = [
    (ANGLE, "angle limit"),
    (RATE, "rate limit"),
    (NON_FINITE, "non-finite value"),
    (SENSOR, "sensor failure"),
    (TIMING, "timing fault"),
    (OUTPUT, "output failure"),
    (ZMP, "ZMP outside the support polygon"),
    (CONTROL, "controller out of its domain"),
    (BOARD, "board fault"),
];

/// The bits a board's latched faults trip (docs/safety.md): a failed
/// encoder or ADC is a sensor failure, an overcurrent or a watchdog
/// trip an output failure, anything else a board fault.
pub const fn from_board(board: drivers::BoardFaults) -> u32 {
    use drivers::BoardFaults as B;
    let mut bits = 0;
    if board.intersects(B::ENCODER.union(B::LOAD_CELLS)) {
        bits |= SENSOR;
    }
    if board.intersects(B::BRIDGE.union(B::WATCHDOG)) {
        bits |= OUTPUT;
    }
    if board.intersects(B::PROTOCOL.union(B::SAMPLING)) {
        bits |= BOARD;
    }
    bits
}

/// The names of the bits set in `bits`, comma separated.
///
/// ```
/// use daq_core::supervisor::fault;
/// use drivers::BoardFaults;
/// let bits = fault::from_board(BoardFaults::ENCODER | BoardFaults::PROTOCOL);
/// assert_eq!(fault::describe(bits), "sensor failure, board fault");
/// ```
pub fn describe(bits: u32) -> String {
    let names: Vec<&str> = NAMES
        .iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, n)| *n)
        .collect();
    if names.is_empty() {
        "none".to_owned()
    } else {
        names.join(", ")
    }
}
