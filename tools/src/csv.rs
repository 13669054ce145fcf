//! Tick states as CSV: one row per tick, a header naming every column with
//! its unit. Used by `daq-export` and by `daq-experiment`'s traces.

use std::io::{self, Write};

use daq::ipc::TickState;

/// The header: every column's name carries its unit (`_m` metres, `_n`
/// newtons, `_nm` newton metres, `_rad_s` rad/s, `_us` microseconds);
/// `flags` and `faults` are the bits of docs/ipc.md (`TickState`).
pub const HEADER: &str = "seq,t_s,state,faults,counts,q_rad,qd_rad_s,u_nm,tau_hat_nm,v_cmd_v,v_applied_v,\
pxc_m,pxm_m,pym_m,cell0_n,cell1_n,cell2_n,cell3_n,cell0_raw,cell1_raw,cell2_raw,cell3_raw,\
flags,wake_latency_us,true_q_rad,true_qd_rad_s,true_tau_p_nm,true_zmp_m";

/// Writes the header line.
pub fn write_header(w: &mut impl Write) -> io::Result<()> {
    writeln!(w, "{HEADER}")
}

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.7}")
    } else {
        String::new()
    }
}

/// Writes one tick; `t0_ns` is the time that becomes `t_s = 0`. A value
/// that is not a number (measured ZMP with nothing on the plate) is an
/// empty cell.
pub fn write_row(w: &mut impl Write, s: &TickState, t0_ns: u64) -> io::Result<()> {
    let t = s.time_ns.saturating_sub(t0_ns) as f64 * 1e-9;
    let f = &s.cell_force;
    let r = &s.cell_raw;
    writeln!(
        w,
        "{},{t:.6},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3},{},{},{},{}",
        s.seq,
        s.state,
        s.faults,
        s.counts,
        num(s.q),
        num(s.qd),
        num(s.u),
        num(s.tau_hat),
        num(s.v_cmd),
        num(s.v_applied),
        num(s.pxc),
        num(s.pxm),
        num(s.pym),
        num(f[0]),
        num(f[1]),
        num(f[2]),
        num(f[3]),
        r[0],
        r[1],
        r[2],
        r[3],
        s.flags,
        f64::from(s.wake_latency_ns) * 1e-3,
        num(s.truth_q),
        num(s.truth_qd),
        num(s.truth_tau_p),
        num(s.truth_zmp),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_has_a_cell_for_every_header_column() {
        let mut out = Vec::new();
        write_row(
            &mut out,
            &TickState {
                seq: 3,
                time_ns: 2_500_000,
                pxm: f64::NAN,
                ..TickState::default()
            },
            500_000,
        )
        .unwrap();
        let row = String::from_utf8(out).unwrap();
        assert_eq!(row.trim_end().split(',').count(), HEADER.split(',').count());
        assert!(row.starts_with("3,0.002000,"));
        assert!(row.contains(",,"), "NaN is an empty cell: {row}");
    }
}
