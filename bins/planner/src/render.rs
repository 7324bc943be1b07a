//! `planner render`: front, side and top views of a planned structure as SVG, in the manner
//! of the paper's Fig. 5c. Primitives matched to a detection, inferred primitives and
//! unmatched detections are drawn differently.

use std::fmt::Write;

use copycell_geometry::{WorldBox, manhattan};
use copycell_model::{Plan, Scene};
use nalgebra::Vector3;

const PANEL: f64 = 320.0;
const PAD: f64 = 24.0;
const DETECTED: &str = "#3b7dd8";
const INFERRED: &str = "#f0a030";
const UNMATCHED: &str = "#d03030";

#[derive(Clone, Copy)]
enum Kind {
    Detected,
    Inferred,
    Unmatched,
}

struct Drawn {
    b: WorldBox,
    kind: Kind,
    label: String,
}

/// One view: which world axes are horizontal, vertical and towards the viewer.
struct View {
    title: &'static str,
    h: usize,
    v: usize,
    depth: usize,
    /// Depth sign: the viewer looks from +depth (1) or −depth (−1).
    toward: f64,
}

const VIEWS: [View; 3] = [
    View { title: "front (from +x)", h: 1, v: 2, depth: 0, toward: 1.0 },
    View { title: "side (from −y)", h: 0, v: 2, depth: 1, toward: -1.0 },
    View { title: "top", h: 0, v: 1, depth: 2, toward: 1.0 },
];

/// The SVG of `plan` for `scene`.
pub fn render(scene: &Scene, plan: &Plan) -> String {
    let mut drawn = Vec::new();
    for step in &plan.steps {
        let size = scene.library.get(step.type_name.as_str()).map_or(Vector3::repeat(0.01), |t| t.size);
        let b = WorldBox::primitive(&size, step.rotated, step.place.position());
        let kind = if step.detection.is_some() { Kind::Detected } else { Kind::Inferred };
        drawn.push(Drawn { b, kind, label: step.object.to_string() });
    }
    for &d in &plan.unmatched_detections {
        if let Some(det) = scene.target.get(d) {
            let size = scene.library.get(det.type_name.as_str()).map_or(Vector3::repeat(0.01), |t| t.size);
            let upright = manhattan::snap(&det.pose.rotation(), &size);
            let b = WorldBox::primitive(&size, upright.orientation.rotated, det.pose.position());
            drawn.push(Drawn { b, kind: Kind::Unmatched, label: format!("#{d}") });
        }
    }
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for d in &drawn {
        for k in 0..3 {
            lo[k] = lo[k].min(d.b.min(k));
            hi[k] = hi[k].max(d.b.max(k));
        }
    }
    if drawn.is_empty() {
        lo = Vector3::zeros();
        hi = Vector3::repeat(0.1);
    }
    lo.z = lo.z.min(scene.table_z);
    let extent = (hi - lo).max().max(0.05);
    let scale = (PANEL - 2.0 * PAD) / extent;
    let width = 3.0 * PANEL;
    let height = PANEL + 60.0;
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for (i, view) in VIEWS.iter().enumerate() {
        let x0 = i as f64 * PANEL;
        let _ = writeln!(svg, r#"<g transform="translate({x0},0)">"#);
        let _ = writeln!(
            svg,
            r##"<rect x="2" y="2" width="{}" height="{}" fill="none" stroke="#ccc"/>"##,
            PANEL - 4.0,
            PANEL - 4.0
        );
        let _ = writeln!(svg, r#"<text x="{PAD}" y="16">{}</text>"#, view.title);
        let px = |w: f64| PAD + (w - lo[view.h]) * scale;
        let py = |w: f64| PANEL - PAD - (w - lo[view.v]) * scale;
        if view.v == 2 {
            let y = py(scene.table_z);
            let _ = writeln!(svg, r##"<line x1="4" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="#888"/>"##, PANEL - 4.0);
        }
        let mut order: Vec<&Drawn> = drawn.iter().collect();
        order.sort_by(|a, b| (view.toward * a.b.center[view.depth]).total_cmp(&(view.toward * b.b.center[view.depth])));
        for d in order {
            let (x, y) = (px(d.b.min(view.h)), py(d.b.max(view.v)));
            let (w, h) = (2.0 * d.b.half[view.h] * scale, 2.0 * d.b.half[view.v] * scale);
            let style = match d.kind {
                Kind::Detected => format!(r##"fill="{DETECTED}" fill-opacity="0.85" stroke="#123""##),
                Kind::Inferred => format!(r##"fill="{INFERRED}" fill-opacity="0.85" stroke="#321""##),
                Kind::Unmatched => {
                    format!(r#"fill="none" stroke="{UNMATCHED}" stroke-width="2" stroke-dasharray="4 3""#)
                }
            };
            let _ = writeln!(
                svg,
                r#"<rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}" {style}><title>{}</title></rect>"#,
                d.label
            );
        }
        let _ = writeln!(svg, "</g>");
    }
    let legend_y = PANEL + 20.0;
    let mut x = PAD;
    for (name, colour, outline) in
        [("detected", DETECTED, false), ("inferred", INFERRED, false), ("unmatched detection", UNMATCHED, true)]
    {
        let style = if outline {
            format!(r#"fill="none" stroke="{colour}" stroke-width="2" stroke-dasharray="4 3""#)
        } else {
            format!(r#"fill="{colour}""#)
        };
        let _ = writeln!(svg, r#"<rect x="{x}" y="{}" width="14" height="14" {style}/>"#, legend_y - 11.0);
        let _ = writeln!(svg, r#"<text x="{}" y="{legend_y}">{name}</text>"#, x + 20.0);
        x += 160.0;
    }
    let _ = writeln!(
        svg,
        r#"<text x="{PAD}" y="{}">plan {}: {:?}, reward {:.2}, {} rollouts, {} steps</text>"#,
        legend_y + 22.0,
        plan.id(),
        plan.status,
        plan.reward,
        plan.rollouts,
        plan.steps.len()
    );
    svg.push_str("</svg>\n");
    svg
}
