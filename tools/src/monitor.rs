//! The live dashboard's model and drawing: what `daq-monitor` keeps of the
//! stream, and how it is drawn (with ratatui, into any backend, so that a
//! test draws it into a buffer).

use std::collections::VecDeque;

use daq_core::supervisor::TripCause;
use daq_core::supervisor::{State, fault};
use daq_ipc::TripCauseInHealth;
use daq_ipc::{Health, TickState, flags};
use ratatui::Frame;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as CanvasLine, Points, Rectangle};
use ratatui::widgets::{
    Axis, Bar, BarChart, BarGroup, Block, Borders, Chart, Dataset, GraphType, Paragraph, Wrap,
};

/// Seconds of history the charts show.
pub const WINDOW_S: f64 = 5.0;

/// What the monitor has seen.
#[derive(Debug, Clone)]
pub struct MonitorState {
    /// Half the base length, m.
    pub half_base: f64,
    /// The latest tick.
    pub last: Option<TickState>,
    /// The latest health report.
    pub health: Option<Health>,
    /// Ticks received.
    pub received: u64,
    /// Sequence numbers missed (as this monitor saw them).
    pub gaps: u64,
    /// The daemon's configuration as it announced it (its limits explain a
    /// fault); `None` until it comes, when the defaults' are shown.
    pub daemon: Option<daq::Config>,
    history: VecDeque<(f64, f64, f64, f64, f64)>,
    t0: Option<u64>,
}

impl MonitorState {
    /// An empty monitor for a support polygon of +-`half_base` m.
    pub fn new(half_base: f64) -> Self {
        Self {
            half_base,
            last: None,
            health: None,
            received: 0,
            gaps: 0,
            daemon: None,
            history: VecDeque::with_capacity(1024),
            t0: None,
        }
    }

    /// Takes one tick; keeps one point per 10 ms for the charts.
    pub fn tick(&mut self, s: &TickState) {
        if let Some(last) = self.last
            && s.seq > last.seq + 1
        {
            self.gaps += s.seq - last.seq - 1;
        }
        self.received += 1;
        let t0 = *self.t0.get_or_insert(s.time_ns);
        let t = s.time_ns.saturating_sub(t0) as f64 * 1e-9;
        if self.history.back().is_none_or(|p| t - p.0 >= 0.01) {
            self.history
                .push_back((t, s.q.to_degrees(), s.v_applied, s.pxc * 1e3, s.pxm * 1e3));
        }
        while self.history.front().is_some_and(|p| t - p.0 > WINDOW_S) {
            self.history.pop_front();
        }
        self.last = Some(*s);
    }

    /// Takes a health report.
    pub fn health(&mut self, h: &Health) {
        self.health = Some(*h);
    }
}

fn chart<'a>(
    title: &'a str,
    unit: &'a str,
    data: &'a [(f64, f64)],
    color: Color,
    bounds: [f64; 2],
    t: [f64; 2],
) -> Chart<'a> {
    let dataset = Dataset::default()
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(Style::default().fg(color))
        .data(data);
    Chart::new(vec![dataset])
        .block(Block::default().borders(Borders::ALL).title(title))
        .x_axis(Axis::default().bounds(t))
        .y_axis(Axis::default().bounds(bounds).labels([
            format!("{:.1}", bounds[0]),
            unit.to_owned(),
            format!("{:.1}", bounds[1]),
        ]))
}

fn bounds(points: &[(f64, f64)], floor: f64) -> [f64; 2] {
    let (mut lo, mut hi) = (-floor, floor);
    for (_, v) in points {
        if v.is_finite() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    [lo * 1.1, hi * 1.1]
}

/// Draws the dashboard.
pub fn draw(frame: &mut Frame<'_>, m: &MonitorState) {
    let status = status_lines(m);
    // As tall as the status wraps to within the borders, up to a third of
    // the screen.
    let inner = frame.area().width.saturating_sub(2).max(1) as usize;
    let wrapped: usize = status
        .iter()
        .map(|l| l.width().div_ceil(inner).max(1))
        .sum();
    let height = (wrapped as u16 + 2).min(frame.area().height / 3).max(4);
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(height),
            Constraint::Min(8),
            Constraint::Length(9),
        ])
        .split(frame.area());
    frame.render_widget(
        Paragraph::new(status)
            .wrap(Wrap { trim: false })
            .block(Block::default().borders(Borders::ALL).title("daqd")),
        rows[0],
    );
    let middle = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(60), Constraint::Percentage(40)])
        .split(rows[1]);
    let charts = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(middle[0]);
    let q: Vec<(f64, f64)> = m.history.iter().map(|p| (p.0, p.1)).collect();
    let v: Vec<(f64, f64)> = m.history.iter().map(|p| (p.0, p.2)).collect();
    let t_end = m.history.back().map_or(WINDOW_S, |p| p.0.max(WINDOW_S));
    let t = [t_end - WINDOW_S, t_end];
    frame.render_widget(
        chart("q [deg]", "deg", &q, Color::Cyan, bounds(&q, 1.0), t),
        charts[0],
    );
    frame.render_widget(
        chart("v applied [V]", "V", &v, Color::Red, bounds(&v, 1.0), t),
        charts[1],
    );
    draw_zmp(frame, middle[1], m);
    draw_latency(frame, rows[2], m);
}

/// The status box's lines: the state, the fault, the serial link.
fn status_lines(m: &MonitorState) -> Vec<Line<'static>> {
    let mut lines = Vec::new();
    match &m.last {
        None => lines.push(Line::from("waiting for daqd's tick state ... (q quits)")),
        Some(s) => {
            let state = State::from_code(s.state).unwrap_or(State::Fault);
            let color = match state {
                State::Balancing => Color::Green,
                State::Armed => Color::Yellow,
                State::Disabled => Color::Gray,
                State::Fault => Color::Red,
            };
            let overruns = m.health.map_or(0, |h| h.overruns);
            let out = if s.flags & flags::OUTPUT_ENABLED != 0 {
                "on"
            } else {
                "off"
            };
            lines.push(Line::from(vec![
                Span::styled(
                    format!(" {} ", state.as_str()),
                    Style::default().fg(Color::Black).bg(color),
                ),
                Span::raw(format!(
                    "  output {out}  seq {}  gaps {}  overruns {overruns}  q {:+.2} deg  v {:+.2} V  (q quits)",
                    s.seq,
                    m.gaps,
                    s.q.to_degrees(),
                    s.v_applied
                )),
            ]));
            // The fault on lines of its own, wrapped, so that its cause
            // and the way out are never cut by the terminal's width.
            lines.push(Line::from(format!(" {}", fault_text(s, m))));
        }
    }
    // The serial link, when the rig is behind one.
    let link = match m.health {
        None => String::new(),
        Some(h) => h
            .link_text()
            .unwrap_or_else(|| "no serial link (simulated rig)".to_owned()),
    };
    lines.push(Line::from(format!(" {link}")));
    lines
}

/// `faults: none`, or the fault's cause (with the daemon's limits, from its
/// health report) and what the operator does next.
fn fault_text(s: &TickState, m: &MonitorState) -> String {
    if s.faults == 0 {
        return "faults: none".to_owned();
    }
    let default = daq::Config::default();
    let daemon = m.daemon.as_ref().unwrap_or(&default);
    let cause = m.health.map(|h| TripCause::from_health(&h));
    let why = match cause {
        Some(c) if c.bits != 0 => c.explain(&daemon.supervisor),
        _ => fault::describe(s.faults),
    };
    let simulated = matches!(daemon.driver, daq::config::DriverConfig::Mock);
    format!(
        "fault: {why} -- {}",
        TripCause::way_out(s.q, &daemon.supervisor, simulated)
    )
}

fn draw_zmp(frame: &mut Frame<'_>, area: Rect, m: &MonitorState) {
    let edge = m.half_base * 1e3;
    let span = edge * 1.6;
    let (pxc, pxm, pym) = m.last.map_or((f64::NAN, f64::NAN, f64::NAN), |s| {
        (s.pxc * 1e3, s.pxm * 1e3, s.pym * 1e3)
    });
    let canvas = Canvas::default()
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title("ZMP [mm]: measured o, computed x"),
        )
        .x_bounds([-span, span])
        .y_bounds([-span, span])
        .paint(move |ctx| {
            ctx.draw(&Rectangle {
                x: -edge,
                y: -edge * 0.6,
                width: 2.0 * edge,
                height: 1.2 * edge,
                color: Color::White,
            });
            ctx.draw(&CanvasLine {
                x1: 0.0,
                y1: -span,
                x2: 0.0,
                y2: span,
                color: Color::DarkGray,
            });
            if pxm.is_finite() {
                ctx.draw(&Points {
                    coords: &[(pxm.clamp(-span, span), pym.clamp(-span, span))],
                    color: Color::Green,
                });
                ctx.print(pxm.clamp(-span, span), pym.clamp(-span, span), "o");
            }
            if pxc.is_finite() {
                ctx.print(pxc.clamp(-span, span), 0.0, "x");
            }
        });
    frame.render_widget(canvas, area);
}

fn draw_latency(frame: &mut Frame<'_>, area: Rect, m: &MonitorState) {
    let labels = [
        "<1", "1", "2", "4", "8", "16", "32", "64", "128", "256", "512", "1k", "2k", "4k", "8k",
        "16k+",
    ];
    let bins = m.health.map_or([0; 16], |h| h.wake_log2_us);
    let bars: Vec<Bar<'_>> = bins
        .iter()
        .zip(labels)
        .map(|(n, label)| Bar::default().value(*n).label(Line::from(label)))
        .collect();
    let title = match m.health {
        Some(h) => format!(
            "wake-up latency [us, power-of-two bins]: p50 {:.0}  p99 {:.0}  p99.9 {:.0}  max {:.0}",
            h.wake_us[0], h.wake_us[1], h.wake_us[2], h.wake_us[3]
        ),
        None => "wake-up latency: waiting for daqd's health report".to_owned(),
    };
    let chart = BarChart::default()
        .block(Block::default().borders(Borders::ALL).title(title))
        .data(BarGroup::default().bars(&bars))
        .bar_width(5)
        .bar_gap(1);
    frame.render_widget(chart, area);
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    #[test]
    fn dashboard_shows_state_gaps_and_latency() {
        let mut m = MonitorState::new(0.0185);
        for seq in [1, 2, 3, 7] {
            m.tick(&TickState {
                seq,
                time_ns: seq * 1_000_000,
                state: State::Balancing as u32,
                q: 0.01,
                pxm: 0.002,
                flags: flags::OUTPUT_ENABLED,
                ..TickState::default()
            });
        }
        m.health(&Health {
            overruns: 2,
            link_state: 1,
            link_crc_errors: 4,
            link_lost_samples: 5,
            wake_us: [12.0, 40.0, 80.0, 120.0],
            wake_log2_us: [0, 0, 0, 0, 10, 200, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0],
            ..Health::default()
        });
        assert_eq!(m.gaps, 3);
        let mut terminal = Terminal::new(TestBackend::new(120, 40)).unwrap();
        terminal.draw(|f| draw(f, &m)).unwrap();
        let screen: String = terminal
            .backend()
            .buffer()
            .content()
            .iter()
            .map(|c| c.symbol())
            .collect();
        assert!(screen.contains("balancing"));
        assert!(screen.contains("gaps 3"));
        assert!(screen.contains("overruns 2"));
        assert!(screen.contains("p99 40"));
        assert!(screen.contains("link: crc=4 framing=0 lost=5"), "{screen}");
    }

    #[test]
    fn a_fault_shows_its_whole_cause_and_the_way_out_on_a_narrow_terminal() {
        let mut m = MonitorState::new(0.0185);
        m.tick(&TickState {
            seq: 9,
            state: State::Fault as u32,
            faults: fault::TIMING,
            q: 1.5,
            ..TickState::default()
        });
        let mut health = Health::default();
        daq_core::supervisor::TripCause {
            bits: fault::TIMING,
            misses: 300,
            longest_stall_ns: 300_200_000,
            ..daq_core::supervisor::TripCause::default()
        }
        .write_to(&mut health);
        m.health(&health);
        let mut terminal = Terminal::new(TestBackend::new(80, 40)).unwrap();
        terminal.draw(|f| draw(f, &m)).unwrap();
        let buffer = terminal.backend().buffer();
        // The screen's rows joined without their borders: wrapped text reads
        // on.
        let text: String = (0..10)
            .map(|y| {
                (1..79)
                    .map(|x| buffer[(x, y)].symbol())
                    .collect::<String>()
                    .trim()
                    .to_owned()
            })
            .collect::<Vec<_>>()
            .join(" ");
        let limit = format!(
            "limit supervisor.timing_fault_ticks = {}",
            daq::Config::default().supervisor.timing_fault_ticks
        );
        for want in [
            "300 deadlines missed in a row",
            &limit,
            "daqctl clear-fault",
            "daqctl stand-up first",
            "no serial link",
        ] {
            assert!(text.contains(want), "{want:?} not in {text:?}");
        }
    }
}
