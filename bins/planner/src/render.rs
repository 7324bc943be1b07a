//! `planner render`: front, side and top views of a planned structure as SVG, in the manner
//! of the paper's Fig. 5c; and, for the picture `copycell up` writes when a build ends, the
//! planned and the built structure side by side at one scale. Primitives matched to a
//! detection, inferred primitives and unmatched detections are drawn differently, inferred
//! ones shaded by how much of them the scene's camera would see (from orange, hidden, to red,
//! in plain view: what it should have detected), and a primitive built off its planned place
//! stands out.

use std::fmt::Write;

use copycell_geometry::{WorldBox, manhattan};
use copycell_model::{Plan, Scene, Step};
use nalgebra::{UnitQuaternion, Vector3};

const PANEL: f64 = 320.0;
const PAD: f64 = 24.0;
/// Between the panels of a side-by-side picture.
const GAP: f64 = 16.0;
const DETECTED: &str = "#3b7dd8";
const INFERRED: &str = "#f0a030";
const UNMATCHED: &str = "#d03030";
const OFF_PLAN: &str = "#b0108a";
const PLANNED_PLACE: &str = "#555";
/// A primitive built further than this from its planned place is marked (m).
pub const OFF_PLAN_M: f64 = 0.002;
/// The text sizes, and the width of an average character of sans-serif as a share of its size.
const TEXT: f64 = 11.0;
const TITLE: f64 = 13.0;
const CHAR: f64 = 0.56;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Detected,
    /// With the fraction the camera would see of it, if the plan says.
    Inferred(Option<f64>),
    Unmatched,
}

struct Drawn {
    b: WorldBox,
    kind: Kind,
    label: String,
    /// Built this far from its plan (m), more than [`OFF_PLAN_M`], and where the plan put it.
    off: Option<(f64, WorldBox)>,
}

/// One structure, to be drawn in three views: a plan, or what was built of one.
pub struct Panel {
    /// Lines above the views, the first in bold; none for `planner render`.
    title: Vec<String>,
    drawn: Vec<Drawn>,
    /// Lines below the views.
    footer: Vec<String>,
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

/// The SVG of `plan` for `scene`: its three views in a row.
pub fn render(scene: &Scene, plan: &Plan) -> String {
    compose(scene, &[Panel::planned(scene, plan)])
}

fn size_of(scene: &Scene, type_name: &str) -> Vector3<f64> {
    scene.library.get(type_name).map_or(Vector3::repeat(0.01), |t| t.size)
}

fn planned_box(scene: &Scene, step: &Step) -> WorldBox {
    WorldBox::primitive(&size_of(scene, step.type_name.as_str()), step.rotated, step.place.position())
}

/// The axis-aligned bounds of a box of `size` turned by `rotation` about `center`.
fn turned_box(size: &Vector3<f64>, rotation: &UnitQuaternion<f64>, center: Vector3<f64>) -> WorldBox {
    WorldBox::new(center, rotation.to_rotation_matrix().matrix().abs() * (size / 2.0))
}

fn kind_of(step: &Step) -> Kind {
    if step.detection.is_some() { Kind::Detected } else { Kind::Inferred(step.visible_fraction) }
}

/// A step's hover text: its id, and for an inferred one the share the camera would see.
fn label_of(step: &Step) -> String {
    match step.visible_fraction {
        Some(v) if step.detection.is_none() => {
            format!("{} (inferred; the camera would see {:.0} %)", step.object, v * 100.0)
        }
        _ => step.object.to_string(),
    }
}

/// The colour of an inferred primitive the camera would see `visible` of: [`INFERRED`]
/// when hidden, through to [`UNMATCHED`] red in plain view.
fn inferred_fill(visible: Option<f64>) -> String {
    let t = visible.unwrap_or(0.0).clamp(0.0, 1.0);
    let rgb = |hex: &str| [1, 3, 5].map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap_or(0) as f64);
    let (a, b) = (rgb(INFERRED), rgb(UNMATCHED));
    let c: Vec<String> = (0..3).map(|k| format!("{:02x}", (a[k] + (b[k] - a[k]) * t).round() as u8)).collect();
    format!("#{}", c.concat())
}

impl Panel {
    /// The plan's primitives, and outlined at their detected poses the detections it leaves
    /// unmatched: what the camera saw that the plan does not explain.
    pub fn planned(scene: &Scene, plan: &Plan) -> Panel {
        let mut drawn: Vec<Drawn> = plan
            .steps
            .iter()
            .map(|s| Drawn { b: planned_box(scene, s), kind: kind_of(s), label: label_of(s), off: None })
            .collect();
        for &d in &plan.unmatched_detections {
            if let Some(det) = scene.target.get(d) {
                let size = size_of(scene, det.type_name.as_str());
                let upright = manhattan::snap(&det.pose.rotation(), &size);
                let b = WorldBox::primitive(&size, upright.orientation.rotated, det.pose.position());
                drawn.push(Drawn { b, kind: Kind::Unmatched, label: format!("unmatched detection #{d}"), off: None });
            }
        }
        let footer = format!(
            "plan {}: {:?}, reward {:.2}, {} rollouts, {} steps",
            plan.id(),
            plan.status,
            plan.reward,
            plan.rollouts,
            plan.steps.len()
        );
        Panel { title: Vec::new(), drawn, footer: vec![footer] }
    }

    /// What was built of `plan`: `built` is the plan with each place pose the built one.
    /// Each primitive is coloured as its planned counterpart, at its built pose; one further
    /// than [`OFF_PLAN_M`] from its planned place is marked, its planned place outlined.
    pub fn built(scene: &Scene, plan: &Plan, built: &Plan) -> Panel {
        let mut worst = 0.0f64;
        let mut off_count = 0;
        let drawn = plan
            .steps
            .iter()
            .zip(&built.steps)
            .map(|(want, got)| {
                let error = (got.place.position() - want.place.position()).norm();
                worst = worst.max(error);
                let b =
                    turned_box(&size_of(scene, got.type_name.as_str()), &got.place.rotation(), got.place.position());
                let off = (error > OFF_PLAN_M).then(|| (error, planned_box(scene, want)));
                off_count += usize::from(off.is_some());
                let label = match off {
                    Some((e, _)) => format!("{} {:.1} mm", want.object, e * 1e3),
                    None => label_of(want),
                };
                Drawn { b, kind: kind_of(want), label, off }
            })
            .collect();
        let footer = vec![
            format!("at most {:.1} mm from the plan", worst * 1e3),
            format!("{off_count} of {} more than {:.0} mm off", built.steps.len(), OFF_PLAN_M * 1e3),
        ];
        Panel { title: Vec::new(), drawn, footer }
    }

    /// The panel with `lines` above its views, the first in bold.
    pub fn titled(mut self, lines: Vec<String>) -> Panel {
        self.title = lines;
        self
    }
}

/// `text` in lines of at most `width` px at `size` px, broken between words.
fn wrap(text: &str, width: f64, size: f64) -> Vec<String> {
    let max = ((width / (CHAR * size)) as usize).max(8);
    let mut lines: Vec<String> = Vec::new();
    for word in text.split(' ') {
        match lines.last_mut() {
            Some(line) if line.chars().count() + 1 + word.chars().count() <= max => {
                line.push(' ');
                line.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

const DASHED: &str = r#"stroke-dasharray="4 3""#;

fn style(kind: Kind) -> String {
    match kind {
        Kind::Detected => format!(r##"fill="{DETECTED}" fill-opacity="0.85" stroke="#123""##),
        Kind::Inferred(visible) => format!(r##"fill="{}" fill-opacity="0.85" stroke="#321""##, inferred_fill(visible)),
        Kind::Unmatched => format!(r#"fill="none" stroke="{UNMATCHED}" stroke-width="2" {DASHED}"#),
    }
}

/// The panels side by side, each a column of its three views, at one scale, with one
/// legend; a single panel has its views in a row.
pub fn compose(scene: &Scene, panels: &[Panel]) -> String {
    let boxes =
        || panels.iter().flat_map(|p| &p.drawn).flat_map(|d| std::iter::once(&d.b).chain(d.off.as_ref().map(|o| &o.1)));
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for b in boxes() {
        for k in 0..3 {
            lo[k] = lo[k].min(b.min(k));
            hi[k] = hi[k].max(b.max(k));
        }
    }
    if boxes().next().is_none() {
        lo = Vector3::zeros();
        hi = Vector3::repeat(0.1);
    }
    lo.z = lo.z.min(scene.table_z);
    let extent = (hi - lo).max().max(0.05);
    let frame = Frame { lo, hi, scale: (PANEL - 2.0 * PAD) / extent };

    let row = panels.len() <= 1;
    let (panel_w, panel_h) = if row { (3.0 * PANEL, PANEL) } else { (PANEL, 3.0 * PANEL) };
    let count = panels.len().max(1) as f64;
    let width = count * panel_w + (count - 1.0) * GAP;
    let text_w = panel_w - PAD;
    let titles: Vec<Vec<String>> =
        panels.iter().map(|p| p.title.iter().flat_map(|l| wrap(l, text_w, TITLE)).collect()).collect();
    let footers: Vec<Vec<String>> =
        panels.iter().map(|p| p.footer.iter().flat_map(|l| wrap(l, text_w, TEXT)).collect()).collect();
    let line = |size: f64| size * 1.45;
    let title_h = titles.iter().map(Vec::len).max().unwrap_or(0) as f64 * line(TITLE);
    let title_h = if title_h > 0.0 { title_h + 8.0 } else { 0.0 };
    let footer_y = title_h + panel_h + line(TEXT) + 4.0;
    let legend_y = footer_y + footers.iter().map(Vec::len).max().unwrap_or(0) as f64 * line(TEXT) + 10.0;
    let off_plan = panels.iter().flat_map(|p| &p.drawn).any(|d| d.off.is_some());
    let built = off_plan || panels.len() > 1;
    let mut legend = vec![
        ("detected (matched to a detection)", style(Kind::Detected)),
        ("inferred (hidden from the camera)", style(Kind::Inferred(None))),
        ("unmatched detection (at its detected pose)", style(Kind::Unmatched)),
    ];
    let shaded = panels.iter().flat_map(|p| &p.drawn).any(|d| matches!(d.kind, Kind::Inferred(Some(_))));
    if shaded {
        legend.insert(2, ("inferred, half in the camera's view", style(Kind::Inferred(Some(0.5)))));
        legend.insert(3, ("inferred, in plain view (should have been seen)", style(Kind::Inferred(Some(1.0)))));
    }
    if built {
        legend.push((
            "built more than 2 mm from its plan",
            format!(r#"fill="none" stroke="{OFF_PLAN}" stroke-width="3""#),
        ));
        legend.push(("its planned place", format!(r#"fill="none" stroke="{PLANNED_PLACE}" {DASHED}"#)));
    }
    // The legend in as many columns as fit across the picture.
    let column = legend.iter().map(|(name, _)| name.chars().count()).max().unwrap_or(0) as f64 * CHAR * TEXT + 44.0;
    let columns = (((width - PAD) / column) as usize).max(1);
    let placed: Vec<(f64, f64, &str, String)> = legend
        .into_iter()
        .enumerate()
        .map(|(k, (name, style))| {
            (PAD + (k % columns) as f64 * column, legend_y + (k / columns) as f64 * 22.0, name, style)
        })
        .collect();
    let height = (placed.last().map_or(legend_y, |p| p.1) + 14.0).ceil();

    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="{TEXT}">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for (p, panel) in panels.iter().enumerate() {
        let px0 = p as f64 * (panel_w + GAP);
        for (k, text) in titles[p].iter().enumerate() {
            let bold = if k == 0 { r#" font-weight="bold""# } else { "" };
            let y = (k as f64 + 1.0) * line(TITLE) - 2.0;
            let _ = writeln!(
                svg,
                r#"<text x="{}" y="{y:.1}" font-size="{TITLE}"{bold}>{}</text>"#,
                px0 + 4.0,
                escape(text)
            );
        }
        for (i, view) in VIEWS.iter().enumerate() {
            let (x0, y0) = if row { (px0 + i as f64 * PANEL, title_h) } else { (px0, title_h + i as f64 * PANEL) };
            draw_view(&mut svg, scene, panel, view, (x0, y0), &frame);
        }
        for (k, text) in footers[p].iter().enumerate() {
            let y = footer_y + k as f64 * line(TEXT);
            let _ = writeln!(svg, r#"<text x="{}" y="{y:.1}">{}</text>"#, px0 + 4.0, escape(text));
        }
    }
    for (x, y, name, style) in placed {
        let _ = writeln!(svg, r#"<rect x="{x:.1}" y="{:.1}" width="14" height="14" {style}/>"#, y - 11.0);
        let _ = writeln!(svg, r#"<text x="{:.1}" y="{y:.1}">{name}</text>"#, x + 20.0);
    }
    svg.push_str("</svg>\n");
    svg
}

/// What the views of a picture show, and at which scale (px/m).
#[derive(Clone, Copy)]
struct Frame {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    scale: f64,
}

/// One view of `panel`, its top left corner at `at`: the structure centred across, and
/// standing on the table's line or, seen from the top, centred up and down.
fn draw_view(svg: &mut String, scene: &Scene, panel: &Panel, view: &View, at: (f64, f64), frame: &Frame) {
    let Frame { lo, hi, scale } = *frame;
    let _ = writeln!(svg, r#"<g transform="translate({},{})">"#, at.0, at.1);
    let _ = writeln!(
        svg,
        r##"<rect x="2" y="2" width="{}" height="{}" fill="none" stroke="#ccc"/>"##,
        PANEL - 4.0,
        PANEL - 4.0
    );
    let _ = writeln!(svg, r#"<text x="{PAD}" y="16">{}</text>"#, view.title);
    let spare = |k: usize| ((PANEL - 2.0 * PAD) - (hi[k] - lo[k]) * scale) / 2.0;
    let (dx, dy) = (spare(view.h), if view.v == 2 { 0.0 } else { spare(view.v) });
    let px = |w: f64| PAD + dx + (w - lo[view.h]) * scale;
    let py = |w: f64| PANEL - PAD - dy - (w - lo[view.v]) * scale;
    if view.v == 2 {
        let y = py(scene.table_z);
        let _ = writeln!(svg, r##"<line x1="4" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="#888"/>"##, PANEL - 4.0);
    }
    let rect = |b: &WorldBox| {
        let (x, y) = (px(b.min(view.h)), py(b.max(view.v)));
        let (w, h) = (2.0 * b.half[view.h] * scale, 2.0 * b.half[view.v] * scale);
        format!(r#"x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}""#)
    };
    let mut order: Vec<&Drawn> = panel.drawn.iter().collect();
    order.sort_by(|a, b| (view.toward * a.b.center[view.depth]).total_cmp(&(view.toward * b.b.center[view.depth])));
    for d in &order {
        let _ = writeln!(svg, r#"<rect {} {}><title>{}</title></rect>"#, rect(&d.b), style(d.kind), escape(&d.label));
    }
    // Over everything else: what was built off its plan, its planned place, and (last, so
    // no outline crosses them) the errors.
    let off: Vec<&&Drawn> = order.iter().filter(|d| d.off.is_some()).collect();
    for d in &off {
        let Some((_, planned)) = &d.off else { continue };
        let _ = writeln!(
            svg,
            r#"<rect {} fill="none" stroke="{PLANNED_PLACE}" stroke-width="1.5" {DASHED}/>"#,
            rect(planned)
        );
        let _ = writeln!(
            svg,
            r#"<rect {} fill="none" stroke="{OFF_PLAN}" stroke-width="3" class="off-plan"><title>{}</title></rect>"#,
            rect(&d.b),
            escape(&d.label)
        );
    }
    for d in &off {
        let (x, y) = (px(d.b.min(view.h)), py(d.b.max(view.v)) - 4.0);
        // On a white halo, so it reads over the boxes.
        for paint in [r#"fill="white" stroke="white" stroke-width="3""#, &format!(r#"fill="{OFF_PLAN}""#)] {
            let _ = writeln!(
                svg,
                r#"<text x="{x:.1}" y="{y:.1}" font-size="10" font-weight="bold" {paint}>{}</text>"#,
                escape(&d.label)
            );
        }
    }
    let _ = writeln!(svg, "</g>");
}

#[cfg(test)]
mod tests {
    use super::*;
    use copycell_model::Pose;
    use nalgebra::Translation3;

    fn demo() -> (Scene, Plan) {
        let a = crate::suite::paper_structures().swap_remove(0);
        let (plan, _) = crate::solve(&a.synth.scene, &crate::Settings::default(), &mut || false).unwrap();
        (a.synth.scene, plan)
    }

    #[test]
    fn a_plan_alone_has_its_views_in_a_row_and_outlines_its_unmatched_detections() {
        let (scene, mut plan) = demo();
        let svg = render(&scene, &plan);
        assert!(svg.starts_with(r#"<svg xmlns="http://www.w3.org/2000/svg" width="960" "#), "{svg}");
        assert!(!svg.contains("unmatched detection #") && !svg.contains("its planned place"));
        // A detection the plan does not explain: drawn outlined in each view.
        let d = plan.steps.iter().find_map(|s| s.detection).unwrap();
        plan.unmatched_detections.push(d);
        let svg = render(&scene, &plan);
        assert_eq!(svg.matches(&format!("unmatched detection #{d}")).count(), 3);
        assert_eq!(svg.matches(&format!(r#"stroke="{UNMATCHED}" stroke-width="2""#)).count(), 3 + 1, "and the legend");
    }

    #[test]
    fn a_build_is_beside_its_plan_and_a_primitive_built_off_its_place_stands_out() {
        let (scene, plan) = demo();
        let mut built = plan.clone();
        let svg = compose(&scene, &[Panel::planned(&scene, &plan), Panel::built(&scene, &plan, &built)]);
        assert!(svg.contains(&format!(r#"width="{}" "#, 2.0 * PANEL + GAP)), "two columns");
        assert!(!svg.contains(r#"class="off-plan""#));
        assert!(svg.contains("at most 0.0 mm from the plan") && svg.contains("0 of 5 more than 2 mm off"), "{svg}");
        // Colours follow the planned counterpart: as many detected boxes on either side.
        let blue = format!(r#"fill="{DETECTED}" fill-opacity"#);
        let detected = plan.steps.iter().filter(|s| s.detection.is_some()).count();
        assert_eq!(svg.matches(&blue).count(), 2 * 3 * detected + 1);

        let step = &mut built.steps[0];
        let name = step.object.to_string();
        step.place = Pose(Translation3::new(0.0, 0.003, 0.0) * step.place.isometry());
        let svg = compose(&scene, &[Panel::planned(&scene, &plan), Panel::built(&scene, &plan, &built)]);
        assert_eq!(svg.matches(r#"class="off-plan""#).count(), 3, "once in each view");
        assert!(svg.contains(&format!("{name} 3.0 mm")) && svg.contains("1 of 5 more than 2 mm off"), "{svg}");
        assert!(svg.contains("its planned place"));
    }

    #[test]
    fn inferred_primitives_are_shaded_by_how_much_the_camera_would_see() {
        // C: its rear arch is inferred.
        let c = crate::suite::paper_structures().swap_remove(2);
        let (scene, (mut plan, _)) =
            (&c.synth.scene, crate::solve(&c.synth.scene, &crate::Settings::default(), &mut || false).unwrap());
        let inferred: Vec<usize> = (0..plan.steps.len()).filter(|&k| plan.steps[k].detection.is_none()).collect();
        assert!(!inferred.is_empty());
        assert!(inferred.iter().all(|&k| plan.steps[k].visible_fraction.is_some_and(|v| v <= 0.5)), "{plan:#?}");
        for &k in &inferred {
            plan.steps[k].visible_fraction = None;
        }
        let plain = render(scene, &plan);
        assert!(!plain.contains("in plain view"), "no shading without fractions");
        for &k in &inferred {
            plan.steps[k].visible_fraction = Some(1.0);
        }
        let svg = render(scene, &plan);
        assert!(svg.contains("in plain view"));
        assert!(svg.contains(&format!(r#"fill="{}""#, inferred_fill(Some(1.0)))));
        assert!(svg.contains("the camera would see 100 %"));
        assert_eq!(inferred_fill(Some(0.0)), INFERRED);
        assert_eq!(inferred_fill(Some(1.0)), UNMATCHED);
    }

    #[test]
    fn long_titles_wrap_between_words() {
        assert_eq!(
            wrap("planned: plan 2e838b4a770255d4 for scene `demo`", 180.0, 10.0),
            ["planned: plan 2e838b4a770255d4", "for scene `demo`"]
        );
    }
}
