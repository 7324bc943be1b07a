//! What `copycell up` says when a build ends: how the plan was made (planning time,
//! rollouts), what the camera saw and what the planner inferred, how far the built structure
//! is from the plan and whether it stands, how long the pipeline took to its first robot
//! command, how fast commands reached the robot side, and where the pictures of the result
//! and of the build's timeline ([`build_timeline`](crate::build_timeline)) are.
//!
//! The plan and its scene are the ones the supervisor saw on `cell/plan` and `cell/scene`
//! ([`Recent`]), or else the build motion stored (`state/build-plan.json`,
//! `state/build-scene.json`), if that is the same plan. With a simulated robot side (`mock`,
//! `ur-sim`) the built structure is its world file (`state/mock-world.json`), if that was laid
//! out for this build; a real robot's is not observed, and the summary says so.

use std::collections::VecDeque;
use std::fmt;
use std::path::{Path, PathBuf};

use copycell_config::durable::write_atomic;
use copycell_config::{Backend, BuildStore, BuildStoreError, CellConfig};
use copycell_messages::CommandDelivery;
use copycell_model::{ContentId, Execution, Outcome, Plan, Scene};
use copycell_planner::render::{self, Panel};
use copycell_planner::{Settings, verify};
use copycell_sim_world::{BuildReport, Where, World};
use nalgebra::Vector3;

use crate::build_timeline::{self, Timeline};

#[derive(Debug, thiserror::Error)]
pub enum SummaryError {
    #[error(transparent)]
    Stored(#[from] BuildStoreError),
    #[error("{}: holds plan {found}, not {wanted}", path.display())]
    OtherPlan { path: PathBuf, found: ContentId, wanted: ContentId },
    #[error("{}: {source}", path.display())]
    Picture { path: PathBuf, source: std::io::Error },
}

/// The newest scenes and plans seen on the channels (a few of each), by id, with when each
/// stage of the pipeline first published them (`CLOCK_MONOTONIC` ns, the header stamps), and
/// motion's reports on the build in progress.
#[derive(Clone, Debug, Default)]
pub struct Recent {
    /// The scene `copycell up --scene` queued itself, and when.
    queued: Option<(ContentId, u64)>,
    scenes: VecDeque<(Scene, u64)>,
    plans: VecDeque<SeenPlan>,
    timeline: Timeline,
}

#[derive(Clone, Debug)]
struct SeenPlan {
    id: ContentId,
    plan: Plan,
    stamp_ns: u64,
    /// Motion's first report of a command sent for it (sent right after the command).
    first_command_ns: Option<u64>,
}

/// How many scenes and plans [`Recent`] keeps.
const RECENT: usize = 8;

/// Keeps `entry` at the back of `list`, at most [`RECENT`] long.
fn keep<T>(list: &mut VecDeque<T>, entry: T) {
    list.push_back(entry);
    if list.len() > RECENT {
        list.pop_front();
    }
}

impl Recent {
    pub fn queued(&mut self, scene: ContentId, at_ns: u64) {
        self.queued = Some((scene, at_ns));
    }

    /// A scene on `cell/scene`; one seen already keeps its first stamp.
    pub fn scene(&mut self, scene: Scene, stamp_ns: u64) {
        let id = scene.id();
        if !self.scenes.iter().any(|(s, _)| s.id() == id) {
            keep(&mut self.scenes, (scene, stamp_ns));
        }
    }

    /// A plan on `cell/plan`; one seen already keeps its first stamp.
    pub fn plan(&mut self, id: ContentId, plan: Plan, stamp_ns: u64) {
        if !self.plans.iter().any(|p| p.id == id) {
            keep(&mut self.plans, SeenPlan { id, plan, stamp_ns, first_command_ns: None });
        }
    }

    /// A report of motion's on `cell/execution`.
    pub fn execution(&mut self, e: &Execution, stamp_ns: u64) {
        self.timeline.record(e, stamp_ns);
        if e.outcome == Outcome::Started {
            self.command_started(e.plan_id, stamp_ns);
        }
    }

    /// A command started for `plan` (motion's `Started` report).
    fn command_started(&mut self, plan: ContentId, stamp_ns: u64) {
        if let Some(p) = self.plans.iter_mut().find(|p| p.id == plan) {
            p.first_command_ns.get_or_insert(stamp_ns);
        }
    }

    fn seen(&self, id: ContentId) -> Option<(&SeenPlan, &(Scene, u64))> {
        let plan = self.plans.iter().find(|p| p.id == id)?;
        let scene = self.scenes.iter().find(|(s, _)| Some(s.id()) == plan.plan.scene_id)?;
        Some((plan, scene))
    }

    /// Plan `id` and the scene it was made for, if both were seen.
    pub fn build(&self, id: ContentId) -> Option<(Plan, Scene)> {
        self.seen(id).map(|(p, (s, _))| (p.plan.clone(), s.clone()))
    }

    /// The pipeline's latency for plan `id`, where the stamps are known.
    pub fn latency(&self, id: ContentId) -> Option<Latency> {
        let (p, (scene, scene_ns)) = self.seen(id)?;
        let queued_ns = self.queued.filter(|(q, _)| *q == scene.id()).map(|(_, at)| at);
        Some(Latency { queued_ns, scene_ns: *scene_ns, plan_ns: p.stamp_ns, first_command_ns: p.first_command_ns? })
    }
}

/// The pipeline's stamps for one build (`CLOCK_MONOTONIC`, ns).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Latency {
    /// The scene file queued into the inbox by `copycell up` (before the cell started).
    pub queued_ns: Option<u64>,
    pub scene_ns: u64,
    pub plan_ns: u64,
    pub first_command_ns: u64,
}

impl fmt::Display for Latency {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ms = |from: u64, to: u64| to.saturating_sub(from) as f64 / 1e6;
        match self.queued_ns {
            Some(q) => write!(
                f,
                "scene queued → on cell/scene {:.0} ms (the cell starting included) → plan +{:.1} ms → first robot command +{:.1} ms; {:.0} ms in all",
                ms(q, self.scene_ns),
                ms(self.scene_ns, self.plan_ns),
                ms(self.plan_ns, self.first_command_ns),
                ms(q, self.first_command_ns)
            ),
            None => write!(
                f,
                "scene on cell/scene → plan +{:.1} ms → first robot command +{:.1} ms",
                ms(self.scene_ns, self.plan_ns),
                ms(self.plan_ns, self.first_command_ns)
            ),
        }
    }
}

/// Whether what was built stands.
#[derive(Clone, Debug, PartialEq)]
pub enum Standing {
    Stands,
    Falls(String),
    /// What was built is not this plan's structure, so it is not judged: why.
    NotJudged(String),
}

/// The built structure, where a simulated robot side reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct Built {
    pub report: BuildReport,
    pub standing: Standing,
}

#[derive(Clone, Debug, PartialEq)]
pub struct BuildSummary {
    pub plan_id: ContentId,
    pub scene_name: String,
    pub plan: Plan,
    pub detected: usize,
    pub inferred: usize,
    pub built: Option<Built>,
    pub latency: Option<Latency>,
    pub delivery: Option<CommandDelivery>,
    pub picture: Option<PathBuf>,
    pub timeline: Option<PathBuf>,
}

/// The stored build of `plan_id`: its plan and scene, if the store holds that plan.
pub fn stored_build(config: &CellConfig, plan_id: ContentId) -> Result<(Plan, Scene), SummaryError> {
    let store = BuildStore::new(&config.state_dir());
    let (plan, scene) = store.read()?;
    if plan.id() != plan_id {
        return Err(SummaryError::OtherPlan { path: store.plan_file().into(), found: plan.id(), wanted: plan_id });
    }
    Ok((plan, scene))
}

/// The built structure of `plan` in the simulated world `world`, and whether it stands: it
/// is judged only if the world was laid out for this build and every primitive was placed.
pub fn built(scene: &Scene, plan: &Plan, world: &World, offset: Vector3<f64>, settings: &Settings) -> Built {
    let report = BuildReport::compare(plan, world, offset);
    let dropped: Vec<String> =
        report.steps.iter().filter(|s| s.at == Some(Where::Dropped)).map(|s| format!("`{}`", s.object)).collect();
    let unplaced = report.steps.iter().filter(|s| s.at != Some(Where::Placed)).count();
    let standing = if !report.same_build {
        Standing::NotJudged("the simulated world was laid out for another build".into())
    } else if !dropped.is_empty() {
        Standing::Falls(format!("{} dropped", dropped.join(", ")))
    } else if unplaced > 0 {
        Standing::NotJudged(format!("{unplaced} primitives are not placed"))
    } else {
        match report.built_plan(plan) {
            None => Standing::NotJudged("the simulated world misses primitives".into()),
            Some(b) => {
                let centres: Vec<Vector3<f64>> = b.steps.iter().map(|s| s.place.position()).collect();
                match verify::built_stands(scene, plan, &centres, settings) {
                    Ok(()) => Standing::Stands,
                    Err(flaw) => Standing::Falls(flaw.to_string()),
                }
            }
        }
    };
    Built { report, standing }
}

/// The summary of the build of `plan_id`, which just ended, with its picture written: the
/// plan and scene from `recent` (or the stored build), the built structure from the simulated
/// robot side's world file (a real robot's is not observed).
pub fn summarise(
    config: &CellConfig,
    plan_id: ContentId,
    recent: &Recent,
    delivery: Option<CommandDelivery>,
) -> Result<BuildSummary, SummaryError> {
    let (plan, scene) = match recent.build(plan_id) {
        Some(b) => b,
        None => stored_build(config, plan_id)?,
    };
    let built = (config.robot.backend != Backend::Ur)
        .then(|| World::load(&config.mock_world_file()))
        .flatten()
        .map(|world| built(&scene, &plan, &world, config.build_area.offset(), &Settings::from_config(config)));
    let mut summary = BuildSummary::new(plan_id, &scene, plan, built);
    summary.latency = recent.latency(plan_id);
    summary.delivery = delivery;
    let dir = config.builds_dir();
    let failed = |source| SummaryError::Picture { path: dir.clone(), source };
    summary.write_picture(&scene, &dir).map_err(failed)?;
    summary.write_timeline(&recent.timeline.marks(plan_id), &dir).map_err(failed)?;
    Ok(summary)
}

impl BuildSummary {
    pub fn new(plan_id: ContentId, scene: &Scene, plan: Plan, built: Option<Built>) -> BuildSummary {
        let detected = plan.steps.iter().filter(|s| s.detection.is_some()).count();
        BuildSummary {
            plan_id,
            scene_name: scene.name.clone(),
            detected,
            inferred: plan.steps.len() - detected,
            plan,
            built,
            latency: None,
            delivery: None,
            picture: None,
            timeline: None,
        }
    }

    /// The summary's lines, for the terminal.
    pub fn lines(&self) -> Vec<String> {
        let p = &self.plan;
        let mut lines = vec![
            format!("build summary of plan {} (scene `{}`):", self.plan_id, self.scene_name),
            format!(
                "  planning: {:?}, reward {:.3}, {} rollouts in {:.1} ms (seed {})",
                p.status, p.reward, p.rollouts, p.elapsed_ms, p.seed
            ),
            format!(
                "  primitives: {} in the plan, {} detected and {} inferred (hidden from the camera); {} detections left unmatched",
                p.steps.len(),
                self.detected,
                self.inferred,
                p.unmatched_detections.len()
            ),
        ];
        match &self.built {
            Some(b) => {
                lines.push(format!("  built: {}", b.report));
                lines.push(match &b.standing {
                    Standing::Stands => {
                        "  stands: yes (every primitive placed, and the exact static check at the built positions)"
                            .to_string()
                    }
                    Standing::Falls(why) => format!("  stands: NO: {why}"),
                    Standing::NotJudged(why) => format!("  stands: not judged: {why}"),
                });
            }
            None => lines.push(
                "  built: not observed (a real robot: photograph the result to compare it with the plan)".to_string(),
            ),
        }
        if let Some(l) = &self.latency {
            lines.push(format!("  latency: {l}"));
        }
        if let Some(d) = self.delivery.filter(|d| d.count > 0) {
            lines.push(format!(
                "  commands: since the robot side started, {} reached it {:.0} µs after publishing on average (max {} µs)",
                d.count,
                d.mean_us().unwrap_or(0.0),
                d.max_us
            ));
        }
        if let Some(path) = &self.picture {
            lines.push(format!("  picture: {}", path.display()));
        }
        if let Some(path) = &self.timeline {
            lines.push(format!("  timeline: {}", path.display()));
        }
        lines
    }

    /// Writes the picture of the result, planned beside built, to `dir/<plan id>.svg`.
    pub fn write_picture(&mut self, scene: &Scene, dir: &Path) -> std::io::Result<PathBuf> {
        let built = self.built.as_ref().and_then(|b| b.report.built_plan(&self.plan));
        let svg = picture(scene, &self.plan, built.as_ref(), self.built.as_ref().map(|b| &b.standing));
        let path = dir.join(format!("{}.svg", self.plan_id));
        write_svg(&path, &svg)?;
        self.picture = Some(path.clone());
        Ok(path)
    }

    /// Writes the timeline of the build, from motion's reports `marks`, to
    /// `dir/<plan id>-timeline.svg`; none if no command was sent.
    pub fn write_timeline(&mut self, marks: &[build_timeline::Mark], dir: &Path) -> std::io::Result<Option<PathBuf>> {
        let steps: Vec<String> = self
            .plan
            .steps
            .iter()
            .map(|s| {
                let inferred = if s.detection.is_none() { " (inferred)" } else { "" };
                format!("{} {}{inferred}", s.object, s.type_name)
            })
            .collect();
        let title = format!("timeline of the build of plan {} (scene `{}`)", self.plan_id, self.scene_name);
        let Some(svg) = build_timeline::svg(&title, &steps, marks) else { return Ok(None) };
        let path = dir.join(format!("{}-timeline.svg", self.plan_id));
        write_svg(&path, &svg)?;
        self.timeline = Some(path.clone());
        Ok(Some(path))
    }
}

fn write_svg(path: &Path, svg: &str) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    write_atomic(path, svg.as_bytes())
}

/// The planned structure (left) beside the built one (right), at one scale, each in the
/// planner's three views.
pub fn picture(scene: &Scene, plan: &Plan, built: Option<&Plan>, standing: Option<&Standing>) -> String {
    let mut title = vec!["planned".to_string(), format!("plan {} for scene `{}`", plan.id(), scene.name)];
    let verdict = match standing {
        Some(Standing::Stands) => "stands".to_string(),
        Some(Standing::Falls(why)) => format!("FALLS: {why}"),
        Some(Standing::NotJudged(why)) => format!("not judged: {why}"),
        None => "not judged".to_string(),
    };
    let panels = match built {
        Some(b) => vec![
            Panel::planned(scene, plan).titled(title),
            Panel::built(scene, plan, b)
                .titled(vec!["built".into(), format!("the simulated robot's world: {verdict}")]),
        ],
        // A lone plan has its views in a row.
        None => {
            title.push(match standing {
                Some(_) => format!("built: not drawn, the simulated world misses primitives ({verdict})"),
                None => "built: not observed (a real robot)".to_string(),
            });
            vec![Panel::planned(scene, plan).titled(title)]
        }
    };
    render::compose(scene, &panels)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

    use super::*;

    /// Motion's report on the first phase of `plan`'s first step.
    fn report(plan: ContentId, outcome: Outcome) -> Execution {
        let phase = copycell_model::Phase::ApproachPick;
        Execution { plan_id: plan, step_index: 0, step_count: 1, phase, outcome, detail: String::new() }
    }

    #[test]
    fn recent_builds_keep_their_first_stamps_and_only_a_few_are_kept() {
        let a = copycell_planner::suite::paper_structures().swap_remove(0);
        let scene = a.synth.scene;
        let (plan, _) = copycell_planner::solve(&scene, &Settings::default(), &mut || false).unwrap();
        let id = plan.id();
        let mut t = Recent::default();
        assert_eq!(t.latency(id), None);
        t.queued(scene.id(), 1_000_000);
        t.scene(scene.clone(), 301_000_000);
        t.scene(scene.clone(), 999_000_000);
        t.plan(id, plan.clone(), 321_000_000);
        assert_eq!(t.latency(id), None, "no command yet");
        t.execution(&report(id, Outcome::Started), 400_000_000);
        t.execution(&report(id, Outcome::Started), 900_000_000);
        assert_eq!(t.build(id), Some((plan.clone(), scene.clone())));
        let l = t.latency(id).unwrap();
        assert_eq!(
            (l.queued_ns, l.scene_ns, l.plan_ns, l.first_command_ns),
            (Some(1_000_000), 301_000_000, 321_000_000, 400_000_000)
        );
        let text = l.to_string();
        assert!(
            text.contains("plan +20.0 ms")
                && text.contains("first robot command +79.0 ms")
                && text.contains("399 ms in all"),
            "{text}"
        );
        // Only the newest few plans are kept: a long-running cell does not grow.
        for k in 0..RECENT as u64 {
            t.plan(ContentId(1000 + k), plan.clone(), 0);
        }
        assert_eq!((t.build(id), t.latency(id)), (None, None));
    }

    #[test]
    fn a_world_built_as_planned_stands_and_one_pushed_off_its_support_falls() {
        use copycell_model::Operator;
        use nalgebra::Translation3;
        let a = copycell_planner::suite::paper_structures().swap_remove(0);
        let scene = &a.synth.scene;
        let (plan, _) = copycell_planner::solve(scene, &Settings::default(), &mut || false).unwrap();
        let offset = Vector3::new(0.1, -0.2, 0.0);
        let mut world = World::laid_out(scene);
        world.build = Some(plan.id());
        for step in &plan.steps {
            let p = world.prims.iter_mut().find(|p| p.id == step.object).unwrap();
            p.pose = Translation3::from(offset) * step.place.isometry();
            p.at = Where::Placed;
            p.picks = 1;
        }
        let b = built(scene, &plan, &world, offset, &Settings::default());
        assert_eq!(b.standing, Standing::Stands);
        assert_eq!(b.report.faults(), Vec::<String>::new());
        assert!(b.report.max_error_m().unwrap() < 1e-9);
        let summary = BuildSummary::new(plan.id(), scene, plan.clone(), Some(b));
        let text = summary.lines().join("\n");
        assert!(text.contains("max 0.000 mm") && text.contains("stands: yes"), "{text}");

        let top = plan.steps.iter().rev().find(|s| s.operator != Operator::PutOnTable).unwrap();
        let size = scene.library.get(top.type_name.as_str()).unwrap().size;
        let k = world.prims.iter().position(|p| p.id == top.object).unwrap();
        world.prims[k].pose.translation.vector.x += size.x.max(size.y);
        let b = built(scene, &plan, &world, offset, &Settings::default());
        assert!(matches!(b.standing, Standing::Falls(_)), "{:?}", b.standing);
        assert!(b.report.max_error_m().unwrap() > 0.01);
        world.prims[k].at = Where::Dropped;
        let b = built(scene, &plan, &world, offset, &Settings::default());
        assert_eq!(b.standing, Standing::Falls(format!("`{}` dropped", top.object)));
        assert_eq!(b.report.faults(), vec![format!("`{}` is dropped, not placed", top.object)]);
        // One still on the table is not judged; nor is a world laid out for another build.
        world.prims[k].at = Where::Table;
        let b = built(scene, &plan, &world, offset, &Settings::default());
        assert_eq!(b.standing, Standing::NotJudged("1 primitives are not placed".into()));
        world.build = Some(ContentId(1));
        let b = built(scene, &plan, &world, offset, &Settings::default());
        assert!(matches!(&b.standing, Standing::NotJudged(why) if why.contains("another build")), "{:?}", b.standing);
        assert!(b.report.faults()[0].contains("another build"));
    }

    #[test]
    fn the_picture_has_the_plan_left_of_what_was_built_and_the_summary_names_both_pictures() {
        let a = copycell_planner::suite::paper_structures().swap_remove(0);
        let scene = &a.synth.scene;
        let (plan, _) = copycell_planner::solve(scene, &Settings::default(), &mut || false).unwrap();
        let svg = picture(scene, &plan, Some(&plan), Some(&Standing::Stands));
        assert_eq!(svg.matches("<svg ").count(), 1);
        assert!(svg.contains("the simulated robot's world: stands"), "{svg}");
        let (planned, built) = (svg.find(">planned</text>").unwrap(), svg.find(">built</text>").unwrap());
        assert!(planned < built && svg[built - 80..built].contains(r#"<text x="340""#), "built is the right column");
        let alone = picture(scene, &plan, None, None);
        assert!(alone.contains("built: not observed") && !alone.contains(">built</text>"));

        let dir = std::env::temp_dir().join(format!("copycell-summary-{}", std::process::id()));
        let mut summary = BuildSummary::new(plan.id(), scene, plan.clone(), None);
        summary.write_picture(scene, &dir).unwrap();
        let mut recent = Recent::default();
        recent.execution(&report(plan.id(), Outcome::Started), 5_000_000);
        recent.execution(&report(plan.id(), Outcome::Completed), 905_000_000);
        let written = summary.write_timeline(&recent.timeline.marks(plan.id()), &dir).unwrap().unwrap();
        assert!(
            std::fs::read_to_string(&written)
                .unwrap()
                .contains(&format!("step 1: {} {}", plan.steps[0].object, plan.steps[0].type_name))
        );
        let text = summary.lines().join("\n");
        assert!(text.contains(&format!("picture: {}", dir.join(format!("{}.svg", plan.id())).display())), "{text}");
        assert!(text.contains(&format!("timeline: {}", written.display())), "{text}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
