//! Tick states as CSV: one row per tick, a header naming every column with
//! its unit. Used by `daq-export` and by `daq-experiment`'s traces.

use std::io::{self, Write};

use daq_ipc::TickState;

/// The header: every column's name ends in its unit, spelled so that it
/// cannot be misread (`_s` seconds, `_rad`, `_rad_s` rad/s, `_N_m` newton
/// metres, `_V` volts, `_m` metres, `_N` newtons, `_us` microseconds;
/// `_raw` ADC counts); `counts` are encoder counts, `flags` and `faults`
/// the bits of docs/ipc.md (`TickState`). docs/recording.md ("CSV columns") lists
/// every column.
pub const HEADER: &str = "seq,t_s,state,faults,counts,q_rad,qd_rad_s,u_N_m,tau_hat_N_m,v_cmd_V,v_applied_V,\
pxc_m,pxm_m,pym_m,cell0_N,cell1_N,cell2_N,cell3_N,cell0_raw,cell1_raw,cell2_raw,cell3_raw,\
flags,wake_latency_us,true_q_rad,true_qd_rad_s,true_tau_p_N_m,true_zmp_m";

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

    /// The unit suffixes a column may end in, as docs/recording.md lists them.
    const SUFFIXES: [&str; 9] = [
        "_s", "_rad", "_rad_s", "_N_m", "_V", "_m", "_N", "_us", "_raw",
    ];

    #[test]
    fn every_column_ends_in_an_unmistakable_unit_or_is_a_count() {
        let counts = ["seq", "state", "faults", "counts", "flags"];
        for column in HEADER.split(',') {
            assert!(
                counts.contains(&column) || SUFFIXES.iter().any(|s| column.ends_with(s)),
                "column `{column}` has no unit suffix of {SUFFIXES:?}"
            );
            assert!(
                !column.ends_with("_nm") && !column.ends_with("_n") && !column.ends_with("_v"),
                "column `{column}`: a lower-case unit reads as another one"
            );
        }
    }

    /// The columns docs/recording.md's "CSV columns" table names (`cell0_N` ...
    /// `cell3_N` stands for the four).
    fn readme_columns() -> Vec<String> {
        let readme =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/recording.md"))
                .expect("docs/recording.md beside the workspace");
        let section = readme
            .split("\n## CSV columns\n")
            .nth(1)
            .expect("docs/recording.md has a `## CSV columns` section");
        let mut names = Vec::new();
        for row in section.lines().take_while(|l| !l.starts_with('#')) {
            let Some(first) = row.strip_prefix("| `") else {
                continue;
            };
            let cell = first.split(" |").next().unwrap_or_default();
            let named: Vec<&str> = cell.split('`').step_by(2).collect();
            if cell.contains("...") {
                let (from, to) = (named[0], named[named.len() - 1]);
                let stem = from.trim_start_matches("cell0");
                assert_eq!(to, format!("cell3{stem}"), "README row {row}");
                names.extend((0..4).map(|i| format!("cell{i}{stem}")));
            } else {
                names.extend(named.iter().map(|n| (*n).to_owned()));
            }
        }
        names
    }

    #[test]
    fn the_readme_lists_every_column_in_order() {
        let header: Vec<&str> = HEADER.split(',').collect();
        assert_eq!(readme_columns(), header);
    }
}
