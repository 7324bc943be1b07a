//! The timeline of a build, written when it ends next to its picture: one row per step of
//! the plan, each of the step's phases a bar from motion's report that it started to its
//! report that it completed, in seconds from the build's first robot command; failures,
//! cancellations and pauses marked. It shows a person where the time of a build went, and
//! where a build stopped.
//!
//! [`Timeline`] keeps the `cell/execution` reports of the build in progress (bounded);
//! [`svg`] draws them.

use std::collections::VecDeque;
use std::fmt::Write;

use copycell_model::{ContentId, Execution, Outcome, Phase};

/// One `cell/execution` report, as the timeline keeps it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mark {
    pub step: u32,
    pub phase: Phase,
    pub outcome: Outcome,
    /// The report's header stamp (`CLOCK_MONOTONIC`, ns).
    pub stamp_ns: u64,
}

/// The reports of the build in progress: those of the plan reported last, at most
/// [`MARKS`] (the oldest go first), so a long-running cell does not grow.
#[derive(Clone, Debug, Default)]
pub struct Timeline {
    plan: Option<ContentId>,
    marks: VecDeque<Mark>,
}

/// How many reports a [`Timeline`] keeps: 64 steps of 8 phases, several reports each.
pub const MARKS: usize = 4096;

impl Timeline {
    /// A report on `cell/execution`; one of another plan starts the timeline afresh.
    pub fn record(&mut self, e: &Execution, stamp_ns: u64) {
        if self.plan != Some(e.plan_id) {
            self.plan = Some(e.plan_id);
            self.marks.clear();
        }
        // A step index no plan can have (a corrupt or foreign report) would make a chart
        // of billions of rows: it is not kept.
        if e.step_index as usize >= copycell_messages::MAX_STEPS {
            tracing::warn!("cell/execution: step index {} is beyond any plan's steps; not charted", e.step_index);
            return;
        }
        if self.marks.len() == MARKS {
            self.marks.pop_front();
        }
        self.marks.push_back(Mark { step: e.step_index, phase: e.phase, outcome: e.outcome, stamp_ns });
    }

    /// The reports kept of the build of `plan`, in the order they came.
    pub fn marks(&self, plan: ContentId) -> Vec<Mark> {
        if self.plan == Some(plan) { self.marks.iter().copied().collect() } else { Vec::new() }
    }
}

/// How a bar ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum End {
    Completed,
    Failed,
    Cancelled,
    /// The build paused with the phase under way.
    Paused,
    /// The way home after the last step, which ends the build.
    Home,
    /// No report ended it.
    Open,
}

/// One phase (or the way home) from start to end, in seconds from the first command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bar {
    pub step: u32,
    pub phase: Phase,
    pub from_s: f64,
    pub to_s: f64,
    pub end: End,
}

/// What the reports of one build draw.
#[derive(Clone, Debug, PartialEq)]
pub struct Chart {
    /// By start.
    pub bars: Vec<Bar>,
    /// When the build was paused, to when it went on (or the last report).
    pub pauses: Vec<(f64, f64)>,
    /// Failures and cancellations: step, when, and which.
    pub stops: Vec<(u32, f64, Outcome)>,
    /// The last report.
    pub end_s: f64,
}

/// The chart of `marks` (in the order they came), from the first `Started`; `None` if no
/// command was started.
pub fn chart(marks: &[Mark]) -> Option<Chart> {
    let t0 = marks.iter().find(|m| m.outcome == Outcome::Started)?.stamp_ns;
    let at = |m: &Mark| m.stamp_ns.saturating_sub(t0) as f64 / 1e9;
    // The phases under way: step, phase, since when.
    let mut open: Vec<(u32, Phase, f64)> = Vec::new();
    let mut chart = Chart { bars: Vec::new(), pauses: Vec::new(), stops: Vec::new(), end_s: 0.0 };
    let mut paused: Option<f64> = None;
    for m in marks.iter().filter(|m| m.stamp_ns >= t0) {
        let t = at(m);
        let under_way = open.iter().position(|&(s, p, _)| s == m.step && p == m.phase);
        let mut close = |end: End| {
            if let Some(k) = under_way {
                let (step, phase, from_s) = open.swap_remove(k);
                chart.bars.push(Bar { step, phase, from_s, to_s: t, end });
            }
        };
        match m.outcome {
            // A phase of several commands starts with its first.
            Outcome::Started => {
                if let Some(from) = paused.take() {
                    chart.pauses.push((from, t));
                }
                if under_way.is_none() {
                    open.push((m.step, m.phase, t));
                }
            }
            Outcome::Completed => close(End::Completed),
            Outcome::Failed => {
                close(End::Failed);
                chart.stops.push((m.step, t, m.outcome));
            }
            Outcome::Cancelled => {
                close(End::Cancelled);
                chart.stops.push((m.step, t, m.outcome));
            }
            Outcome::Paused => {
                close(End::Paused);
                paused.get_or_insert(t);
            }
            Outcome::BuildDone => close(End::Home),
            Outcome::Rejected => {}
        }
        chart.end_s = chart.end_s.max(t);
    }
    let end_s = chart.end_s;
    chart.bars.extend(open.into_iter().map(|(step, phase, from_s)| Bar {
        step,
        phase,
        from_s,
        to_s: end_s,
        end: End::Open,
    }));
    chart.pauses.extend(paused.map(|from| (from, end_s)));
    chart.bars.sort_by(|a, b| a.from_s.total_cmp(&b.from_s));
    Some(chart)
}

/// Each phase's colour, in [`Phase::ALL`]'s order; the way home is grey, failures red.
const COLOURS: [&str; 8] = ["#4e79a7", "#76b7b2", "#59a14f", "#edc948", "#f28e2b", "#b07aa1", "#9c755f", "#e377c2"];
const HOME: &str = "#9a9a9a";
const STOP: &str = "#d62728";
const WIDTH: f64 = 960.0;
const ROW: f64 = 20.0;
const BAR: f64 = 14.0;
const TEXT: f64 = 12.0;
/// The width of an average character of sans-serif, as a share of its size.
const CHAR: f64 = 0.55;

fn colour(phase: Phase) -> &'static str {
    COLOURS[phase as usize % COLOURS.len()]
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The step between the time axis's ticks: a round one, with at most a dozen ticks.
fn tick_step(span_s: f64) -> f64 {
    const STEPS: [f64; 14] = [0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0];
    STEPS.into_iter().find(|s| span_s / s <= 12.0).unwrap_or(3600.0)
}

/// The timeline of a build as SVG: `title` on top, a row per step labelled from `steps`
/// (the plan's steps, in order), the bars of `marks` (the build's reports, in the order they
/// came); `None` if no command was started.
pub fn svg(title: &str, steps: &[String], marks: &[Mark]) -> Option<String> {
    let chart = chart(marks)?;
    let home = chart.bars.iter().any(|b| b.end == End::Home);
    let seen = chart.bars.iter().map(|b| b.step as usize + 1).chain(chart.stops.iter().map(|s| s.0 as usize + 1));
    let step_rows = seen.max().unwrap_or(0).max(steps.len());
    let rows = step_rows + usize::from(home);
    let label = |k: usize| match steps.get(k) {
        Some(name) => format!("step {}: {name}", k + 1),
        None if k == step_rows => "the way home".to_string(),
        None => format!("step {}", k + 1),
    };
    let label_w = (0..rows).map(|k| label(k).chars().count()).max().unwrap_or(0) as f64 * CHAR * TEXT + 20.0;
    // Room on the right for the last row's time.
    let (x0, x1) = (label_w.clamp(100.0, 400.0), WIDTH - 44.0);
    let span = chart.end_s.max(0.1);
    let scale = (x1 - x0) / span;
    let x = |t: f64| x0 + t * scale;
    let top = 58.0;
    let row_y = |k: usize| top + k as f64 * ROW;
    let bottom = row_y(rows);
    let row_of = |b: &Bar| if b.end == End::Home { step_rows } else { b.step as usize };

    let mut svg = String::new();
    let legend_y = bottom + 52.0;
    let height = legend_y + 2.0 * 22.0;
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" viewBox="0 0 {WIDTH} {height}" font-family="sans-serif" font-size="{TEXT}">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(svg, r#"<text x="12" y="22" font-size="14" font-weight="bold">{}</text>"#, escape(title));
    let _ = writeln!(
        svg,
        r#"<text x="12" y="42">{} steps in {:.1} s; each bar is a phase, from motion's report that it started to its report that it completed</text>"#,
        steps.len(),
        chart.end_s
    );
    // Rows, striped, and the time grid.
    for k in 0..rows {
        if k % 2 == 1 {
            let _ = writeln!(
                svg,
                r##"<rect x="4" y="{:.1}" width="{:.1}" height="{ROW}" fill="#f3f3f3"/>"##,
                row_y(k),
                WIDTH - 8.0
            );
        }
        let _ = writeln!(svg, r#"<text x="8" y="{:.1}">{}</text>"#, row_y(k) + ROW / 2.0 + 4.0, escape(&label(k)));
    }
    let step = tick_step(span);
    let mut k = 0.0;
    while k * step <= span + 1e-9 {
        let (t, tx) = (k * step, x(k * step));
        let _ =
            writeln!(svg, r##"<line x1="{tx:.1}" y1="{top}" x2="{tx:.1}" y2="{:.1}" stroke="#ddd"/>"##, bottom + 4.0);
        let digits = if step < 1.0 { 1 } else { 0 };
        let _ = writeln!(svg, r#"<text x="{tx:.1}" y="{:.1}" text-anchor="middle">{t:.digits$}</text>"#, bottom + 18.0);
        k += 1.0;
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">seconds from the first robot command</text>"#,
        (x0 + x1) / 2.0,
        bottom + 34.0
    );
    for &(from, to) in &chart.pauses {
        let _ = writeln!(
            svg,
            r##"<rect class="pause" x="{:.2}" y="{top}" width="{:.2}" height="{:.1}" fill="#888" fill-opacity="0.3"><title>paused {:.2} s</title></rect>"##,
            x(from),
            (to - from) * scale,
            bottom - top,
            to - from
        );
        let _ = writeln!(svg, r#"<text x="{:.1}" y="{:.1}" font-size="10">paused</text>"#, x(from) + 2.0, top - 3.0);
    }
    for b in &chart.bars {
        let fill = if b.end == End::Home { HOME } else { colour(b.phase) };
        let stroke = match b.end {
            End::Failed | End::Cancelled => format!(r#" stroke="{STOP}" stroke-width="2""#),
            End::Open | End::Paused => r##" stroke="#333" stroke-dasharray="3 2""##.to_string(),
            End::Completed | End::Home => String::new(),
        };
        let name = if b.end == End::Home { "the way home" } else { b.phase.name() };
        let _ = writeln!(
            svg,
            r#"<rect class="phase" data-step="{}" data-phase="{}" x="{:.3}" y="{:.1}" width="{:.3}" height="{BAR}" fill="{fill}"{stroke}><title>step {} {name}: {:.2} s, from {:.2} s ({:?})</title></rect>"#,
            b.step,
            b.phase.name(),
            x(b.from_s),
            row_y(row_of(b)) + (ROW - BAR) / 2.0,
            (b.to_s - b.from_s) * scale,
            b.step + 1,
            b.to_s - b.from_s,
            b.from_s,
            b.end
        );
    }
    // Each row's time, from its first start to its last end, after its bars.
    for k in 0..rows {
        let of_row = || chart.bars.iter().filter(|b| row_of(b) == k);
        let (Some(from), Some(to)) =
            (of_row().map(|b| b.from_s).reduce(f64::min), of_row().map(|b| b.to_s).reduce(f64::max))
        else {
            continue;
        };
        let _ = writeln!(
            svg,
            r##"<text x="{:.1}" y="{:.1}" font-size="10" fill="#555">{:.1} s</text>"##,
            x(to) + 4.0,
            row_y(k) + ROW / 2.0 + 4.0,
            to - from
        );
    }
    for &(step, t, outcome) in &chart.stops {
        let (cx, cy) = (x(t), row_y(step as usize) + ROW / 2.0);
        let _ = writeln!(
            svg,
            r#"<path class="stop" d="M{:.1},{:.1} l10,10 m0,-10 l-10,10" stroke="{STOP}" stroke-width="2.5"/>"#,
            cx - 5.0,
            cy - 5.0
        );
        let what = if outcome == Outcome::Failed { "failed" } else { "cancelled" };
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" fill="{STOP}" font-weight="bold">{what}</text>"#,
            cx + 8.0,
            cy + 4.0
        );
    }
    // The legend: the phases on one line, the marks on the next.
    let mut lx = 12.0;
    for phase in Phase::ALL {
        let _ = writeln!(
            svg,
            r#"<rect x="{lx:.1}" y="{:.1}" width="14" height="14" fill="{}"/>"#,
            legend_y - 11.0,
            colour(phase)
        );
        let _ = writeln!(svg, r#"<text x="{:.1}" y="{legend_y:.1}">{}</text>"#, lx + 18.0, phase.name());
        lx += 18.0 + phase.name().len() as f64 * CHAR * TEXT + 16.0;
    }
    let y = legend_y + 22.0;
    let _ = writeln!(svg, r#"<rect x="12" y="{:.1}" width="14" height="14" fill="{HOME}"/>"#, y - 11.0);
    let _ = writeln!(svg, r#"<text x="30" y="{y:.1}">the way home</text>"#);
    let _ =
        writeln!(svg, r#"<path d="M140,{:.1} l10,10 m0,-10 l-10,10" stroke="{STOP}" stroke-width="2.5"/>"#, y - 10.0);
    let _ = writeln!(svg, r#"<text x="156" y="{y:.1}">failed or cancelled</text>"#);
    let _ =
        writeln!(svg, r##"<rect x="300" y="{:.1}" width="14" height="14" fill="#888" fill-opacity="0.3"/>"##, y - 11.0);
    let _ = writeln!(svg, r#"<text x="318" y="{y:.1}">paused</text>"#);
    let _ = writeln!(
        svg,
        r##"<rect x="390" y="{:.1}" width="14" height="14" fill="none" stroke="#333" stroke-dasharray="3 2"/>"##,
        y - 11.0
    );
    let _ = writeln!(svg, r#"<text x="408" y="{y:.1}">not completed</text>"#);
    svg.push_str("</svg>\n");
    Some(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mark(step: u32, phase: Phase, outcome: Outcome, ms: u64) -> Mark {
        Mark { step, phase, outcome, stamp_ns: 7_000_000_000 + ms * 1_000_000 }
    }

    /// Two steps of every phase, phase k of step s taking (k + 1) × 100 ms after a 50 ms
    /// gap, then the way home; `(from_ms, to_ms)` of each phase too.
    fn build() -> (Vec<Mark>, Vec<(u64, u64)>) {
        let (mut marks, mut spans, mut t) = (Vec::new(), Vec::new(), 0);
        for step in 0..2 {
            for phase in Phase::ALL {
                let d = (phase as u64 + 1) * 100;
                marks.push(mark(step, phase, Outcome::Started, t));
                marks.push(mark(step, phase, Outcome::Started, t + d / 2)); // a second command
                marks.push(mark(step, phase, Outcome::Completed, t + d));
                spans.push((t, t + d));
                t += d + 50;
            }
        }
        marks.push(mark(1, Phase::Retreat, Outcome::Started, t));
        marks.push(mark(1, Phase::Retreat, Outcome::BuildDone, t + 400));
        (marks, spans)
    }

    /// The `(x, width)` of each phase bar, in the order drawn.
    fn bars(svg: &str) -> Vec<(f64, f64)> {
        let attr = |rect: &str, name: &str| -> f64 {
            let key = format!(r#" {name}=""#);
            let start = rect.find(&key).unwrap() + key.len();
            rect[start..].split('"').next().unwrap().parse().unwrap()
        };
        svg.split(r#"<rect class="phase""#).skip(1).map(|r| (attr(r, "x"), attr(r, "width"))).collect()
    }

    #[test]
    fn every_phase_is_a_bar_in_order_as_wide_as_it_took() {
        let (marks, spans) = build();
        let names = vec!["pillar".to_string(), "beam".to_string()];
        let svg = svg("timeline of plan 1", &names, &marks).unwrap();
        let drawn = bars(&svg);
        assert_eq!(drawn.len(), 2 * 8 + 1, "8 phases a step and the way home");
        for phase in Phase::ALL {
            assert_eq!(
                svg.matches(&format!(r#"data-phase="{}""#, phase.name())).count(),
                2 + usize::from(phase == Phase::Retreat)
            );
            assert!(svg.contains(&format!(">{}</text>", phase.name())), "{} in the legend", phase.name());
        }
        assert!(svg.contains("step 1: pillar") && svg.contains("step 2: beam") && svg.contains("the way home"));
        // In order, none overlapping the next, each as wide as its phase took.
        let px_per_ms = drawn[0].1 / (spans[0].1 - spans[0].0) as f64;
        for (k, (&(x, w), &(from, to))) in drawn.iter().zip(&spans).enumerate() {
            assert!((w - (to - from) as f64 * px_per_ms).abs() < 0.05, "bar {k}: {w} px");
            assert!((x - drawn[0].0 - from as f64 * px_per_ms).abs() < 0.05, "bar {k} at {x}");
            if let Some(&(next, _)) = drawn.get(k + 1) {
                assert!(x + w < next, "bar {k} ends before the next starts");
            }
        }
        assert!(drawn[0].1 > 5.0, "the shortest phase is visible: {} px", drawn[0].1);
        assert!(!svg.contains(r#"class="stop""#) && !svg.contains(r#"class="pause""#));
    }

    #[test]
    fn failures_and_pauses_are_marked_and_the_phase_goes_on_after_them() {
        let marks = vec![
            mark(0, Phase::ApproachPick, Outcome::Started, 0),
            mark(0, Phase::ApproachPick, Outcome::Completed, 1000),
            mark(0, Phase::DescendPick, Outcome::Started, 1100),
            mark(0, Phase::DescendPick, Outcome::Failed, 1500),
            mark(0, Phase::DescendPick, Outcome::Paused, 1500),
            mark(0, Phase::DescendPick, Outcome::Started, 4500),
            mark(0, Phase::DescendPick, Outcome::Completed, 5000),
            mark(0, Phase::Grasp, Outcome::Started, 5100),
        ];
        let c = chart(&marks).unwrap();
        let ends: Vec<End> = c.bars.iter().map(|b| b.end).collect();
        assert_eq!(ends, [End::Completed, End::Failed, End::Completed, End::Open]);
        assert_eq!(c.pauses, [(1.5, 4.5)]);
        assert_eq!(c.stops, [(0, 1.5, Outcome::Failed)]);
        assert_eq!(c.end_s, 5.1);
        let svg = svg("t", &["pillar".to_string()], &marks).unwrap();
        assert_eq!(svg.matches(r#"class="stop""#).count(), 1);
        assert_eq!(svg.matches(r#"class="pause""#).count(), 1);
        assert!(svg.contains(">failed</text>"));
        assert_eq!(svg.matches("the way home").count(), 1, "in the legend only: no way home was reported");
    }

    #[test]
    fn no_command_no_timeline_and_only_the_newest_build_is_kept() {
        assert_eq!(svg("t", &[], &[mark(0, Phase::Retreat, Outcome::BuildDone, 0)]), None);
        let report = |plan: u64, step: u32| Execution {
            plan_id: ContentId(plan),
            step_index: step,
            step_count: 64,
            phase: Phase::Grasp,
            outcome: Outcome::Started,
            detail: String::new(),
        };
        let mut t = Timeline::default();
        t.record(&report(1, 0), 10);
        t.record(&report(2, 0), 20);
        assert_eq!(t.marks(ContentId(1)), []);
        for k in 0..MARKS as u64 + 5 {
            t.record(&report(2, 1), 30 + k);
        }
        let kept = t.marks(ContentId(2));
        assert_eq!((kept.len(), kept[0].stamp_ns), (MARKS, 35), "bounded, the oldest gone");
    }
}
