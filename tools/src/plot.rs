//! Figures like the paper's Figures 5-7 from a recording: the angle, the
//! voltage, the computed against the measured ZMP with the support
//! polygon's edges, and the observer's estimate; in simulated records the
//! ground truth beside the estimates. Lines under the title and marks on
//! the time axis (see [`crate::annotate`]) say how the run was set up and
//! what happened in it.

use std::path::Path;
use std::sync::Once;

use daq_ipc::{TickState, flags};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::annotate::{Mark, MarkKind};

pub mod axis;
pub mod labels;

use labels::Rect;

/// DejaVu Sans (see `assets/DejaVuSans-LICENSE.txt`): bundled so that no
/// system font library is needed.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// What to draw.
#[derive(Debug, Clone, Copy)]
pub struct Figure<'a> {
    /// The ticks, in time order.
    pub states: &'a [TickState],
    /// Half the base length, m: the support polygon's edges.
    pub half_base: f64,
    /// Title over the figure.
    pub title: &'a str,
    /// Smaller lines under the title (how the run was set up, the causes
    /// of its faults).
    pub notes: &'a [String],
    /// Vertical lines on every panel's time axis, labelled on the first.
    pub marks: &'a [Mark],
}

/// A mark's colour.
fn mark_color(kind: MarkKind) -> RGBColor {
    match kind {
        MarkKind::State => RGBColor(0, 110, 160),
        MarkKind::Fault => RGBColor(200, 0, 0),
        MarkKind::Command => RGBColor(140, 90, 0),
        MarkKind::Stop => RGBColor(90, 90, 90),
    }
}

/// Points of one series, thinned to about `max` for drawing.
fn series(
    states: &[TickState],
    t0: u64,
    max: usize,
    f: impl Fn(&TickState) -> f64,
) -> Vec<(f64, f64)> {
    let step = (states.len() / max.max(1)).max(1);
    states
        .iter()
        .step_by(step)
        .map(|s| (s.time_ns.saturating_sub(t0) as f64 * 1e-9, f(s)))
        .filter(|(_, v)| v.is_finite())
        .collect()
}

type Area<'a, DB> = DrawingArea<DB, Shift>;

/// One line of a panel: its legend, colour and points.
type Trace<'a> = (&'a str, RGBColor, &'a [(f64, f64)]);

/// Where a panel's marks go, and whether their labels are written there.
#[derive(Clone, Copy)]
struct Marks<'a> {
    marks: &'a [Mark],
    labelled: bool,
}

fn panel<DB: DrawingBackend>(
    area: &Area<'_, DB>,
    caption: &str,
    y_label: &str,
    t_end: f64,
    lines: &[Trace<'_>],
    extra_y: &[f64],
    marks: Marks<'_>,
) -> Result<(), String> {
    let mut all: Vec<&[(f64, f64)]> = lines.iter().map(|l| l.2).collect();
    let extra_points: Vec<(f64, f64)> = extra_y.iter().map(|y| (0.0, *y)).collect();
    all.push(&extra_points);
    let (lo, hi) = axis::value_range(&all, 1e-3);
    let decimals = axis::tick_decimals(&axis::ticks(lo, hi));
    let y_format = |v: &f64| axis::tick_label(*v, decimals);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 20))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..t_end.max(1e-3), lo..hi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_label)
        .y_labels(axis::Y_LABELS)
        .y_label_formatter(&y_format)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    for (name, color, points) in lines {
        let color = *color;
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(*name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    for y in extra_y {
        let y = *y;
        chart
            .draw_series(LineSeries::new(
                [(0.0, y), (t_end, y)],
                BLACK.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
    }
    for mark in marks.marks {
        let color = mark_color(mark.kind);
        chart
            .draw_series(DashedLineSeries::new(
                [(mark.t_s, lo), (mark.t_s, hi)],
                6,
                4,
                color.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
    }
    if marks.labelled {
        let legends: Vec<&str> = lines.iter().map(|l| l.0).collect();
        draw_labels(area, &chart, marks.marks, &legends)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| e.to_string())
}

/// The font of the marks' labels and of the legend.
const LABEL_FONT: (&str, u32) = ("sans-serif", 14);

/// The legend's box in the panel (`SeriesLabelPosition::UpperRight`, as
/// plotters lays it out: its lines at 1.25 times the font size, a 30 px
/// sample of each line, 10 px margins, 5 px from the corner), with a few
/// pixels to spare, relative to `area`.
fn legend_box<DB: DrawingBackend>(area: &Area<'_, DB>, plot: Rect, legends: &[&str]) -> Rect {
    let font = TextStyle::from(LABEL_FONT.into_font());
    let widest = legends
        .iter()
        .filter_map(|l| area.estimate_text_size(l, &font).ok())
        .map(|(w, _)| w as i32)
        .max()
        .unwrap_or(0);
    let w = widest + 30 + 20 + 4;
    let h = (legends.len() as f64 * f64::from(LABEL_FONT.1) * 1.25).ceil() as i32 + 20 + 4;
    Rect {
        x0: plot.x1 - 5 - w,
        y0: plot.y0,
        x1: plot.x1,
        y1: plot.y0 + 5 + h,
    }
}

/// Writes the marks' labels in the first panel, each beside its line and
/// staggered in rows so that none overlaps another or the legend
/// ([`labels::layout`]); the labels that find no row are counted in one
/// line at the panel's bottom left.
fn draw_labels<DB: DrawingBackend>(
    area: &Area<'_, DB>,
    chart: &ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    marks: &[Mark],
    legends: &[&str],
) -> Result<(), String> {
    let (base_x, base_y) = area.get_base_pixel();
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let plot = Rect {
        x0: xr.start - base_x,
        y0: yr.start - base_y,
        x1: xr.end - base_x,
        y1: yr.end - base_y,
    };
    let font = TextStyle::from(LABEL_FONT.into_font());
    let texts: Vec<String> = marks.iter().map(|m| format!(" {} ", m.label)).collect();
    let sizes: Vec<(i32, i32)> = texts
        .iter()
        .map(|t| {
            let (w, h) = area.estimate_text_size(t, &font).unwrap_or((0, 0));
            (w as i32, h as i32)
        })
        .collect();
    let xs: Vec<i32> = marks
        .iter()
        .map(|m| chart.backend_coord(&(m.t_s, 0.0)).0 - base_x)
        .collect();
    let boxes = labels::layout(&xs, &sizes, plot, &[legend_box(area, plot, legends)]);
    for ((mark, text), found) in marks.iter().zip(&texts).zip(&boxes) {
        if let Some(b) = found {
            let color = mark_color(mark.kind);
            // A pale backing, so a label over a trace still reads.
            area.draw(&Rectangle::new(
                [(b.x0, b.y0), (b.x1, b.y1)],
                WHITE.mix(0.75).filled(),
            ))
            .map_err(|e| e.to_string())?;
            let style = font.color(&color).pos(Pos::new(HPos::Left, VPos::Top));
            area.draw(&Text::new(text.as_str(), (b.x0, b.y0), style))
                .map_err(|e| e.to_string())?;
        }
    }
    let left_out = boxes.iter().filter(|b| b.is_none()).count();
    if left_out > 0 {
        let style = font.color(&BLACK).pos(Pos::new(HPos::Left, VPos::Bottom));
        let text = format!(" {left_out} marks too close to label (their lines are drawn) ");
        area.draw(&Text::new(
            text,
            (plot.x0 + labels::GAP, plot.y1 - labels::GAP),
            style,
        ))
        .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(root: &Area<'_, DB>, fig: &Figure<'_>) -> Result<(), String> {
    register_font();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (Some(first), Some(last)) = (fig.states.first(), fig.states.last()) else {
        return Err("no tick in the record".into());
    };
    let t0 = first.time_ns;
    let t_end = last.time_ns.saturating_sub(t0) as f64 * 1e-9;
    let mut titled = root
        .titled(fig.title, ("sans-serif", 26))
        .map_err(|e| e.to_string())?;
    for note in fig.notes {
        titled = titled
            .titled(note, ("sans-serif", 15))
            .map_err(|e| e.to_string())?;
    }
    let labelled = Marks {
        marks: fig.marks,
        labelled: true,
    };
    let unlabelled = Marks {
        labelled: false,
        ..labelled
    };
    let rows = titled.split_evenly((4, 1));
    let truth = fig.states.iter().any(|s| s.flags & flags::TRUTH_VALID != 0);
    let n = 3000;
    let q = series(fig.states, t0, n, |s| s.q.to_degrees());
    let q_true = series(fig.states, t0, n, |s| s.truth_q.to_degrees());
    let mut q_lines: Vec<Trace<'_>> = vec![("q (encoder)", BLUE, &q)];
    if truth {
        q_lines.push(("q true", RGBColor(120, 120, 120), &q_true));
    }
    panel(&rows[0], "Angle", "q [deg]", t_end, &q_lines, &[], labelled)?;
    let v = series(fig.states, t0, n, |s| s.v_applied);
    panel(
        &rows[1],
        "Armature voltage",
        "v [V]",
        t_end,
        &[("v applied", RED, &v)],
        &[],
        unlabelled,
    )?;
    let pxc = series(fig.states, t0, n, |s| s.pxc * 1e3);
    let pxm = series(fig.states, t0, n, |s| s.pxm * 1e3);
    let zt = series(fig.states, t0, n, |s| s.truth_zmp * 1e3);
    let edge = fig.half_base * 1e3;
    let mut z_lines: Vec<Trace<'_>> = vec![
        ("p_xm measured", RGBColor(0, 150, 0), &pxm),
        ("p_xc computed", MAGENTA, &pxc),
    ];
    if truth {
        z_lines.push(("ZMP true", RGBColor(120, 120, 120), &zt));
    }
    panel(
        &rows[2],
        &format!("ZMP (support polygon +-{edge:.1} mm in black)"),
        "ZMP [mm]",
        t_end,
        &z_lines,
        &[edge, -edge],
        unlabelled,
    )?;
    let hat = series(fig.states, t0, n, |s| s.tau_hat * 1e3);
    let tau = series(fig.states, t0, n, |s| s.truth_tau_p * 1e3);
    let mut t_lines: Vec<Trace<'_>> = vec![("tau_fp estimate", BLUE, &hat)];
    if truth {
        t_lines.push(("tau_p true (no friction)", RGBColor(120, 120, 120), &tau));
    }
    panel(
        &rows[3],
        "Disturbance observer",
        "torque [mN m]",
        t_end,
        &t_lines,
        &[],
        unlabelled,
    )?;
    root.present().map_err(|e| e.to_string())
}

/// The formats a figure is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A PNG image.
    Png,
    /// An SVG drawing.
    Svg,
}

/// The format `path` names by its extension, `.png` or `.svg` (any case).
pub fn format_of(path: &Path) -> Result<Format, String> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => Ok(Format::Png),
        Some("svg") => Ok(Format::Svg),
        _ => Err(format!(
            "{}: expected a name ending in .png or .svg (the figure's format is taken from it)",
            path.display()
        )),
    }
}

/// Draws `fig` into `path`, PNG or SVG by its extension ([`format_of`]):
/// drawn in memory, then written, so that a write that fails (a full
/// disk, a read-only folder) is said as the system says it. It is written
/// under a temporary name and renamed, so that an interrupt or a failure
/// never leaves a partial (or empty) figure under `path`.
pub fn draw_file(path: &Path, fig: &Figure<'_>) -> Result<(), String> {
    let format = format_of(path)?;
    let bytes = draw_bytes(format, fig, path)?;
    crate::whole::write(path, bytes)
        .map_err(|e| e.replace(": cannot write:", ": cannot write the figure:"))
}

/// Draws `fig` in memory, encoded in `format`; `path`, the figure's own
/// name, is the one its errors give.
fn draw_bytes(format: Format, fig: &Figure<'_>, path: &Path) -> Result<Vec<u8>, String> {
    const SIZE: (u32, u32) = (1200, 1400);
    let cannot_draw = |e: String| format!("{}: cannot draw: {e}", path.display());
    match format {
        Format::Svg => {
            let mut text = String::new();
            draw(
                &SVGBackend::with_string(&mut text, SIZE).into_drawing_area(),
                fig,
            )
            .map_err(|e| cannot_draw(e.to_string()))?;
            Ok(text.into_bytes())
        }
        Format::Png => {
            let mut pixels = vec![0u8; SIZE.0 as usize * SIZE.1 as usize * 3];
            draw(
                &BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area(),
                fig,
            )
            .map_err(|e| cannot_draw(e.to_string()))?;
            let mut png = std::io::Cursor::new(Vec::new());
            image::write_buffer_with_format(
                &mut png,
                &pixels,
                SIZE.0,
                SIZE.1,
                image::ColorType::Rgb8,
                image::ImageFormat::Png,
            )
            .map_err(|e| cannot_draw(e.to_string()))?;
            Ok(png.into_inner())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure_of(states: &[TickState]) -> Figure<'_> {
        Figure {
            states,
            half_base: 0.1,
            title: "t",
            notes: &[],
            marks: &[],
        }
    }

    #[test]
    fn a_link_or_a_file_at_the_temporary_name_is_kept_and_named() {
        let dir = std::env::temp_dir().join(format!("plot-planted-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let states: Vec<TickState> = (0..10)
            .map(|i| TickState {
                seq: i,
                ..TickState::default()
            })
            .collect();
        let keep = dir.join("keep.txt");
        std::fs::write(&keep, "the user's\n").unwrap();
        let fig = dir.join("f.png");
        let part = crate::whole::partial_name(&fig);
        std::os::unix::fs::symlink(&keep, &part).unwrap();
        let e = draw_file(&fig, &figure_of(&states)).unwrap_err();
        assert!(
            e.contains("its temporary name") && e.contains("is kept"),
            "{e}"
        );
        assert_eq!(std::fs::read_to_string(&keep).unwrap(), "the user's\n");
        assert_eq!(std::fs::read_link(&part).unwrap(), keep, "the link kept");
        assert!(!fig.exists());
        std::fs::remove_file(&part).unwrap();
        std::fs::write(&part, "a file of the user's\n").unwrap();
        assert!(draw_file(&fig, &figure_of(&states)).is_err());
        assert_eq!(
            std::fs::read_to_string(&part).unwrap(),
            "a file of the user's\n"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_figure_is_written_whole_under_its_name_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("plot-partial-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let states: Vec<TickState> = (0..100)
            .map(|i| TickState {
                seq: i,
                time_ns: i * 1_000_000,
                ..TickState::default()
            })
            .collect();
        let good = dir.join("fig.svg");
        draw_file(&good, &figure_of(&states)).unwrap();
        assert!(std::fs::metadata(&good).unwrap().len() > 0);
        assert!(
            !crate::whole::partial_name(&good).exists(),
            "the temporary name is gone"
        );
        // A folder in the figure's place: the rename fails, and neither a
        // partial figure nor the temporary file is left.
        let taken = dir.join("taken.svg");
        std::fs::create_dir_all(&taken).unwrap();
        let e = draw_file(&taken, &figure_of(&states)).unwrap_err();
        assert!(e.contains("taken.svg: cannot write the figure"), "{e}");
        assert!(taken.is_dir() && !crate::whole::partial_name(&taken).exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
