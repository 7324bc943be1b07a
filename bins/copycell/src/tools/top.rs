//! `copycell top`: the status snapshot live in the terminal, redrawn at 5 Hz; q (or Esc, or
//! Ctrl-C) quits. The drawing is a pure function of a [`Status`], tested without a terminal.

use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph};
use ratatui::{DefaultTerminal, Frame};

use super::observer::Observer;
use super::status::{Status, build_line, channel_rows, process_rows, robot_line};

/// How often the screen is redrawn.
pub const REFRESH: Duration = Duration::from_millis(200);
/// Rates and latencies are over this much of the recent past.
pub const WINDOW: Duration = Duration::from_secs(2);
/// How often channels that could not be tapped are tried again.
const RETRY: Duration = Duration::from_secs(1);
/// The taps are read this often between redraws.
const POLL: Duration = Duration::from_millis(1);

/// Runs the live view until the operator quits.
pub fn run(observer: &mut Observer) -> std::io::Result<()> {
    let mut terminal = ratatui::try_init()?;
    let result = show(&mut terminal, observer);
    ratatui::try_restore()?;
    result
}

fn show(terminal: &mut DefaultTerminal, observer: &mut Observer) -> std::io::Result<()> {
    let mut retried = Instant::now();
    loop {
        let redraw = Instant::now() + REFRESH;
        while Instant::now() < redraw {
            observer.poll(WINDOW);
            if event::poll(POLL)? && quits(&event::read()?) {
                return Ok(());
            }
        }
        if retried.elapsed() >= RETRY {
            observer.retry();
            retried = Instant::now();
        }
        let status = observer.snapshot(WINDOW);
        terminal.draw(|frame| draw(frame, &status))?;
    }
}

fn quits(e: &Event) -> bool {
    let Event::Key(k) = e else { return false };
    k.kind == KeyEventKind::Press
        && (matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
            || (k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL)))
}

/// Draws one snapshot: the cell, its processes, its channels, the build and the robot.
pub fn draw(frame: &mut Frame, status: &Status) {
    let bold = Style::default().add_modifier(Modifier::BOLD);
    let title = if status.cell_running {
        Line::from(vec![
            Span::styled(format!(" cell `{}` ", status.prefix), bold),
            Span::styled("running", Style::default().fg(Color::Green)),
            Span::raw(format!(" (supervisor pid {}) ", status.supervisor_pid.unwrap_or(0))),
        ])
    } else {
        Line::from(vec![
            Span::styled(format!(" cell `{}` ", status.prefix), bold),
            Span::styled("not running", Style::default().fg(Color::Red)),
            Span::raw(" (no `copycell up`) "),
        ])
    };
    let processes: Vec<Line> = process_rows(&status.processes)
        .into_iter()
        .enumerate()
        .map(|(k, row)| match k {
            0 => Line::styled(row, bold),
            k if status.processes[k - 1].alive => Line::raw(row),
            _ => Line::styled(row, Style::default().fg(Color::Red)),
        })
        .collect();
    let channels: Vec<Line> = channel_rows(&status.channels)
        .into_iter()
        .enumerate()
        .map(|(k, row)| if k == 0 { Line::styled(row, bold) } else { Line::raw(row) })
        .collect();
    let build = status.build.as_ref().map_or_else(|| "none seen".into(), build_line);
    let robot = status.robot.as_ref().map_or_else(|| "no state seen".into(), robot_line);
    let [procs, chans, rest, help] = Layout::vertical([
        Constraint::Length(processes.len().max(2) as u16 + 2),
        Constraint::Length(channels.len() as u16 + 2),
        Constraint::Min(4),
        Constraint::Length(1),
    ])
    .areas(frame.area());
    frame.render_widget(Paragraph::new(processes).block(Block::bordered().title(title)), procs);
    let window = format!(" channels: rates and latencies over the last {:.0} s ", status.window_ms as f64 / 1000.0);
    frame.render_widget(Paragraph::new(channels).block(Block::bordered().title(window)), chans);
    let lines = vec![
        Line::from(vec![Span::styled("build: ", bold), Span::raw(build)]),
        Line::from(vec![Span::styled("robot: ", bold), Span::raw(robot)]),
    ];
    frame.render_widget(
        Paragraph::new(lines).wrap(ratatui::widgets::Wrap { trim: false }).block(Block::bordered()),
        rest,
    );
    frame.render_widget(Line::raw(" q quits · refreshed 5 times a second"), help);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tools::status::{ChannelView, ProcessView, RobotView};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    fn screen(status: &Status) -> String {
        let mut terminal = Terminal::new(TestBackend::new(110, 30)).unwrap();
        terminal.draw(|f| draw(f, status)).unwrap();
        let buffer = terminal.backend().buffer();
        (0..buffer.area.height)
            .map(|y| (0..buffer.area.width).map(|x| buffer[(x, y)].symbol()).collect::<String>() + "\n")
            .collect()
    }

    #[test]
    fn the_screen_shows_processes_channels_build_and_robot() {
        let status = Status {
            prefix: "demo_".into(),
            cell_running: true,
            supervisor_pid: Some(99),
            window_ms: 2000,
            processes: vec![ProcessView {
                name: "motion".into(),
                alive: true,
                pid: Some(1234),
                uptime_s: Some(65.0),
                restarts: 1,
                last_exit: None,
                last_error: String::new(),
            }],
            channels: vec![ChannelView {
                name: "cell/robot/state".into(),
                tapped: true,
                publishers: Some(1),
                subscribers: Some(2),
                rate_hz: 125.0,
                last_age_ms: Some(3.0),
                latency_p50_us: Some(90.0),
                latency_p99_us: Some(300.0),
                note: None,
            }],
            robot: Some(RobotView {
                mode: "Running".into(),
                safety_mode: "Normal".into(),
                program_running: true,
                q_rad: [0.0; 6],
                gripper_width_m: 0.08,
                holding: false,
            }),
            ..Status::default()
        };
        let text = screen(&status);
        for expected in
            ["cell `demo_` running", "motion", "1m 05s", "cell/robot/state", "125.0", "mode Running", "q quits"]
        {
            assert!(text.contains(expected), "{expected:?} missing from\n{text}");
        }
        let down = Status { cell_running: false, ..status };
        assert!(screen(&down).contains("not running"));
    }

    #[test]
    fn q_escape_and_ctrl_c_quit() {
        use ratatui::crossterm::event::KeyEvent;
        let key = |code, modifiers| Event::Key(KeyEvent::new(code, modifiers));
        assert!(quits(&key(KeyCode::Char('q'), KeyModifiers::NONE)));
        assert!(quits(&key(KeyCode::Esc, KeyModifiers::NONE)));
        assert!(quits(&key(KeyCode::Char('c'), KeyModifiers::CONTROL)));
        assert!(!quits(&key(KeyCode::Char('c'), KeyModifiers::NONE)));
    }
}
