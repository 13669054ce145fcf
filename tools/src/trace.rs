//! The per-tick trace of a lockstep run as CSV: one row per tick, a header
//! naming each column with its unit.

use std::io::{self, Write};

use daq::LockstepTick;

/// The CSV header: every column's name carries its unit.
pub const HEADER: &str = "tick,t_s,counts,q_rad,qd_rad_s,tau_hat_nm,u_nm,v_requested_v,v_applied_v,saturated,\
pxc_m,pxm_m,pym_m,cell_force_total_n,cell0_raw,cell1_raw,cell2_raw,cell3_raw,\
true_q_rad,true_qd_rad_s,true_tau_p_nm,true_tau_fp_nm,true_zmp_m";

/// Writes the header line.
pub fn write_header(w: &mut impl Write) -> io::Result<()> {
    writeln!(w, "{HEADER}")
}

/// Writes one tick as a CSV row.
pub fn write_row(w: &mut impl Write, t: &LockstepTick) -> io::Result<()> {
    let o = &t.out;
    let c = &t.reading.cells;
    let truth = &t.truth;
    writeln!(
        w,
        "{},{:.4},{},{:.6},{:.5},{:.7},{:.7},{:.4},{:.4},{},{:.6},{:.6},{:.6},{:.5},{},{},{},{},{:.6},{:.5},{:.7},{:.7},{:.6}",
        t.tick,
        t.time,
        t.reading.counts,
        o.q,
        o.qd,
        o.tau_hat,
        o.u,
        o.voltage.requested,
        o.voltage.volts,
        u8::from(o.voltage.saturated),
        o.zmp_computed.x,
        o.zmp_measured.x,
        o.zmp_measured.y,
        o.zmp_measured.total,
        c[0],
        c[1],
        c[2],
        c[3],
        truth.q,
        truth.qd,
        truth.forces.tau_p,
        truth.tau_fp,
        truth.forces.zmp_x,
    )
}
