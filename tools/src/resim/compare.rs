//! Tick against tick: the first output that differs.

use daq_ipc::TickState;

/// The first field that differs between a recorded tick and its
/// re-simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// The tick's seq.
    pub seq: u64,
    /// The field.
    pub field: &'static str,
    /// Its recorded value.
    pub recorded: String,
    /// Its re-simulated value.
    pub replayed: String,
}

/// Bit for bit (two NaNs are the same: a record writes NaN as `null`).
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// The first tick and field in which `replayed` differs from `recorded`
/// (compared in order, field by field: q, qd, u, tau_hat, v_cmd,
/// v_applied, pxc, pxm, pym, cell_force, counts, state, faults, warnings,
/// flags).
pub fn first_difference(recorded: &[TickState], replayed: &[TickState]) -> Option<Difference> {
    for (r, p) in recorded.iter().zip(replayed) {
        let numbers = [
            ("q", r.q, p.q),
            ("qd", r.qd, p.qd),
            ("u", r.u, p.u),
            ("tau_hat", r.tau_hat, p.tau_hat),
            ("v_cmd", r.v_cmd, p.v_cmd),
            ("v_applied", r.v_applied, p.v_applied),
            ("pxc", r.pxc, p.pxc),
            ("pxm", r.pxm, p.pxm),
            ("pym", r.pym, p.pym),
        ];
        let forces = (0..4).map(|i| ("cell_force", r.cell_force[i], p.cell_force[i]));
        for (field, a, b) in numbers.into_iter().chain(forces) {
            if !same(a, b) {
                return Some(Difference {
                    seq: r.seq,
                    field,
                    recorded: format!("{a:e}"),
                    replayed: format!("{b:e}"),
                });
            }
        }
        let words = [
            ("counts", r.counts, p.counts),
            ("state", i64::from(r.state), i64::from(p.state)),
            ("faults", i64::from(r.faults), i64::from(p.faults)),
            ("warnings", i64::from(r.warnings), i64::from(p.warnings)),
            ("flags", i64::from(r.flags), i64::from(p.flags)),
        ];
        for (field, a, b) in words {
            if a != b {
                return Some(Difference {
                    seq: r.seq,
                    field,
                    recorded: a.to_string(),
                    replayed: b.to_string(),
                });
            }
        }
    }
    None
}
