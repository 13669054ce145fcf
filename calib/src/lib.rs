//! Load-cell calibration: the solver and the `daq-calib` tool (see the calibration issue; nothing here yet).
