//! Warning bits (`TickState::warnings`): reported, not tripped on.

/// The measured ZMP is outside the support polygon (ZMP action `warn`).
pub const ZMP: u32 = 1 << 0;
/// The voltage is saturated.
pub const SATURATED: u32 = 1 << 1;
/// A sensor read failed this tick (the last good value was used).
pub const SENSOR: u32 = 1 << 2;
/// This tick came after an overrun.
pub const OVERRUN: u32 = 1 << 3;
