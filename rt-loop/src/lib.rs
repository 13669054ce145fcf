//! Periodic real-time executor (filled by the real-time loop issue).
