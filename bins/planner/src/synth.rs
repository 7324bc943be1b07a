//! The scene synthesiser: random stable structures built with the planner's own operator
//! grammar, seen by a simulated calibrated camera, with realistic pose-estimation errors.
//!
//! Visibility is decided by casting camera rays at the boxes (parry3d): a primitive is
//! detected when at least `min_visible_fraction` of its projected area is visible, and even
//! then missed `miss_rate` of the time. A detection's position gets Gaussian noise, lateral
//! and along the viewing ray separately (depth is what a monocular estimator gets worst), and
//! its yaw gets Gaussian noise. False positives and tilted outliers can be added on request.
//! The scene carries the image's foreground mask, as a segmentation against the empty table
//! would give it: the cells whose ray meets a primitive, seen or not.

use copycell_geometry::silhouette::Silhouette;
use copycell_geometry::visibility::visibility;
use copycell_geometry::{Orientation, WorldBox};
use copycell_model::{Camera, Detection, Foreground, LayoutPrimitive, Library, Name, Pose, PrimitiveType, Scene};
use nalgebra::{IsometryMatrix3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use crate::positions::{Goal, Rigour, place_towards};
use crate::problem::Problem;
use crate::settings::Settings;
use crate::stability::{self, Stability};
use copycell_geometry::Axis;

use crate::strips::{Action, Item, Rules, State, Support, SupportKind};

/// Where the target structures stand, and where the layout lies (world frame, m).
pub const STRUCTURE_CENTER: Vector2<f64> = Vector2::new(0.5, 0.25);
/// Rounds of letting stacked primitives follow their supports' final places.
const RECENTRE_ROUNDS: usize = 3;
/// Generated structures stay below this height (m): three to five layers, as in the paper.
const MAX_HEIGHT_M: f64 = 0.16;

#[derive(Clone, Debug, PartialEq)]
pub struct SynthSettings {
    /// Camera distance from the structure's centre (m).
    pub distance_m: (f64, f64),
    /// Camera elevation above the table (degrees).
    pub elevation_deg: (f64, f64),
    /// Camera azimuth around the structure, 0° looking along world −x, "in front" (degrees).
    pub azimuth_deg: (f64, f64),
    pub min_visible_fraction: f64,
    pub miss_rate: f64,
    /// Position noise across the viewing ray (m, σ).
    pub lateral_sigma_m: f64,
    /// Position noise along the viewing ray (m, σ).
    pub depth_sigma_m: f64,
    pub yaw_sigma_deg: f64,
    pub false_positives: usize,
    pub outliers: usize,
    /// Rays per side of a primitive's projected rectangle when deciding visibility.
    pub visibility_samples: usize,
    /// The foreground mask's cell (pixels), `None` for a scene without a mask.
    pub mask_cell_px: Option<u32>,
}

impl Default for SynthSettings {
    fn default() -> Self {
        SynthSettings {
            distance_m: (0.55, 0.75),
            elevation_deg: (20.0, 35.0),
            azimuth_deg: (-30.0, 30.0),
            min_visible_fraction: 0.3,
            miss_rate: 0.03,
            lateral_sigma_m: 0.0015,
            depth_sigma_m: 0.003,
            yaw_sigma_deg: 1.5,
            false_positives: 0,
            outliers: 0,
            visibility_samples: 24,
            mask_cell_px: Some(4),
        }
    }
}

/// One primitive of a target structure as built.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthPrim {
    pub type_name: Name,
    pub rotated: bool,
    pub center: Vector3<f64>,
    /// What it was put on, as indices into [`Truth::prims`] (built before it).
    pub support: Support,
}

/// A target structure as built, in build order.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth {
    pub prims: Vec<TruthPrim>,
}

/// Where a detection came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// A visible primitive of the truth (its index).
    Seen(usize),
    /// A visible primitive of the truth, estimated tilted.
    Outlier(usize),
    FalsePositive,
}

/// A synthesised scene with its ground truth.
#[derive(Clone, Debug)]
pub struct Synthesized {
    pub scene: Scene,
    pub truth: Truth,
    /// Per truth primitive, the visible fraction of its projected area.
    pub visible: Vec<f64>,
    /// Per detection of `scene.target`, where it came from.
    pub sources: Vec<Source>,
}

impl Synthesized {
    /// Indices into `scene.target` of the detections of real, upright primitives: the ones a
    /// successful plan must match.
    pub fn true_detections(&self) -> Vec<usize> {
        self.sources.iter().enumerate().filter(|(_, s)| matches!(s, Source::Seen(_))).map(|(i, _)| i).collect()
    }
}

/// A builder for hand-made structures.
pub struct Blueprint<'a> {
    library: &'a Library,
    pub truth: Truth,
}

impl<'a> Blueprint<'a> {
    pub fn new(library: &'a Library) -> Self {
        Blueprint { library, truth: Truth { prims: Vec::new() } }
    }

    fn size(&self, type_name: &str) -> Vector3<f64> {
        self.library.get(type_name).map_or(Vector3::repeat(0.01), |t| t.size)
    }

    fn push(&mut self, type_name: &str, rotated: bool, center: Vector3<f64>, support: Support) -> usize {
        let type_name = Name::new(type_name).unwrap_or_else(|e| panic!("blueprint type {type_name}: {e}"));
        self.truth.prims.push(TruthPrim { type_name, rotated, center, support });
        self.truth.prims.len() - 1
    }

    fn top(&self, i: usize) -> f64 {
        let p = &self.truth.prims[i];
        p.center.z + self.size(p.type_name.as_str()).z / 2.0
    }

    /// On the table, its centre at `xy` relative to the structure centre.
    pub fn table(&mut self, type_name: &str, rotated: bool, xy: [f64; 2]) -> usize {
        let h = self.size(type_name).z / 2.0;
        let c = STRUCTURE_CENTER + Vector2::from(xy);
        self.push(type_name, rotated, Vector3::new(c.x, c.y, h), Support::Table)
    }

    /// On primitive `below`, offset by `dxy` from its centre.
    pub fn on(&mut self, type_name: &str, rotated: bool, below: usize, dxy: [f64; 2]) -> usize {
        let z = self.top(below) + self.size(type_name).z / 2.0;
        let c = self.truth.prims[below].center.xy() + Vector2::from(dxy);
        self.push(type_name, rotated, Vector3::new(c.x, c.y, z), Support::On(below as u8))
    }

    /// Bridging primitives `a` and `b` (equal tops), centred between them.
    pub fn across(&mut self, type_name: &str, rotated: bool, a: usize, b: usize) -> usize {
        let z = self.top(a) + self.size(type_name).z / 2.0;
        let (ca, cb) = (self.truth.prims[a].center.xy(), self.truth.prims[b].center.xy());
        let c = (ca + cb) / 2.0;
        let d = cb - ca;
        let (axis, forward) = if d.x.abs() >= d.y.abs() { (Axis::X, d.x > 0.0) } else { (Axis::Y, d.y > 0.0) };
        let (low, high) = if forward { (a as u8, b as u8) } else { (b as u8, a as u8) };
        self.push(type_name, rotated, Vector3::new(c.x, c.y, z), Support::Along { axis, low, high })
    }
}

/// A camera at `eye` looking at `at`, image x to the right (OpenCV axes), 720×540, f = 600 px.
pub fn look_at(eye: Point3<f64>, at: Point3<f64>) -> Camera {
    let z = (at - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Camera {
        t_world_camera: IsometryMatrix3::from_parts(Translation3::from(eye.coords), r),
        k: Matrix3::new(600.0, 0.0, 360.0, 0.0, 600.0, 270.0, 0.0, 0.0, 1.0),
        width: 720,
        height: 540,
    }
}

/// A camera placed at random within the settings' ranges, looking at the structure.
pub fn random_camera(settings: &SynthSettings, at: Point3<f64>, rng: &mut SmallRng) -> Camera {
    let uniform = |rng: &mut SmallRng, (lo, hi): (f64, f64)| if hi > lo { rng.random_range(lo..hi) } else { lo };
    let d = uniform(rng, settings.distance_m);
    let el = uniform(rng, settings.elevation_deg).to_radians();
    let az = uniform(rng, settings.azimuth_deg).to_radians();
    let eye = at + Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin()) * d;
    look_at(eye, at)
}

/// `truth` seen by a camera placed at random (within `settings`) around its centre.
pub fn observe_at_random(
    name: &str,
    library: &Library,
    truth: &Truth,
    settings: &SynthSettings,
    rng: &mut SmallRng,
) -> Synthesized {
    let center = truth.prims.iter().map(|p| p.center).sum::<Vector3<f64>>() / truth.prims.len().max(1) as f64;
    let camera = random_camera(settings, Point3::from(center), rng);
    synthesize(name, library, truth, &camera, settings, rng)
}

/// A standard normal sample (Box-Muller).
fn gaussian(rng: &mut SmallRng) -> f64 {
    let u: f64 = rng.random_range(f64::EPSILON..1.0);
    let v: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn type_of<'l>(library: &'l Library, name: &Name) -> &'l PrimitiveType {
    library.get(name.as_str()).unwrap_or_else(|| panic!("truth type {name} is not in the library"))
}

/// The primitives of `truth` laid out on the table, well apart, yaw 0.
pub fn layout_for(library: &Library, truth: &Truth) -> Vec<LayoutPrimitive> {
    truth
        .prims
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (at, yaw) = layout_slot(i);
            let size = type_of(library, &p.type_name).size;
            LayoutPrimitive {
                id: Name::new(&format!("L{i}")).unwrap_or_else(|e| panic!("layout id: {e}")),
                type_name: p.type_name,
                pose: Pose::new(
                    Vector3::new(at.x, at.y, size.z / 2.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                ),
            }
        })
        .collect()
}

/// Where the `i`-th primitive lies before the build: on rings around the robot's base on its
/// −y side (radius 0.42, 0.55 and 0.68 m, within the arm's reach from above), 17 cm apart
/// along the ring, long side along it, so that no two touch and every one can be picked;
/// centred 20° behind −y, clear of the build area in front of the target.
fn layout_slot(i: usize) -> (Vector2<f64>, f64) {
    const RINGS: [(f64, usize); 3] = [(0.55, 7), (0.42, 5), (0.68, 8)];
    let (mut k, mut ring) = (i, 0);
    while ring + 1 < RINGS.len() && k >= RINGS[ring].1 {
        k -= RINGS[ring].1;
        ring += 1;
    }
    let (radius, slots) = RINGS[ring];
    // 17 cm of arc between slots, centred on −y; beyond the last ring's slots, further out.
    let spacing = 0.17 / radius;
    let lap = k / slots;
    let k = k % slots;
    let angle = -110f64.to_radians() + spacing * (k as f64 - (slots as f64 - 1.0) / 2.0);
    let r = radius + 0.13 * lap as f64;
    (Vector2::new(r * angle.cos(), r * angle.sin()), angle + std::f64::consts::FRAC_PI_2)
}

/// Sees `truth` with `camera`, and writes the scene a pose estimator would have produced.
pub fn synthesize(
    name: &str,
    library: &Library,
    truth: &Truth,
    camera: &Camera,
    settings: &SynthSettings,
    rng: &mut SmallRng,
) -> Synthesized {
    let boxes: Vec<WorldBox> = truth
        .prims
        .iter()
        .map(|p| WorldBox::primitive(&type_of(library, &p.type_name).size, p.rotated, p.center))
        .collect();
    let visible: Vec<f64> =
        (0..boxes.len()).map(|i| visibility(camera, &boxes, i, settings.visibility_samples).fraction()).collect();
    let r_wc = camera.t_world_camera.rotation;
    let mut target = Vec::new();
    let mut sources = Vec::new();
    let mut seen: Vec<usize> = Vec::new();
    for (i, p) in truth.prims.iter().enumerate() {
        if visible[i] < settings.min_visible_fraction || rng.random_bool(settings.miss_rate.clamp(0.0, 1.0)) {
            continue;
        }
        let noise = r_wc
            * Vector3::new(
                settings.lateral_sigma_m * gaussian(rng),
                settings.lateral_sigma_m * gaussian(rng),
                settings.depth_sigma_m * gaussian(rng),
            );
        let yaw = if p.rotated { std::f64::consts::FRAC_PI_2 } else { 0.0 }
            + settings.yaw_sigma_deg.to_radians() * gaussian(rng);
        target.push(Detection {
            type_name: p.type_name,
            score: rng.random_range(0.96..0.999),
            pose: Pose::new(p.center + noise, UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)),
        });
        sources.push(Source::Seen(i));
        seen.push(target.len() - 1);
    }
    for _ in 0..settings.outliers.min(seen.len()) {
        let k = seen.swap_remove(rng.random_range(0..seen.len()));
        let Source::Seen(i) = sources[k] else { continue };
        let tilt = rng.random_range(15f64..40.0).to_radians();
        let axis = if rng.random_bool(0.5) { Vector3::x_axis() } else { Vector3::y_axis() };
        let pose = &target[k].pose;
        target[k].pose = Pose::new(pose.position(), UnitQuaternion::from_axis_angle(&axis, tilt) * pose.rotation());
        sources[k] = Source::Outlier(i);
    }
    let types = library.types();
    for _ in 0..settings.false_positives {
        let t = &types[rng.random_range(0..types.len())];
        let angle = rng.random_range(0.0..std::f64::consts::TAU);
        let reach = rng.random_range(0.12..0.18);
        let xy = STRUCTURE_CENTER + Vector2::new(angle.cos(), angle.sin()) * reach;
        target.push(Detection {
            type_name: t.name,
            score: rng.random_range(0.95..0.99),
            pose: Pose::new(Vector3::new(xy.x, xy.y, t.size.z / 2.0 + 0.04), UnitQuaternion::identity()),
        });
        sources.push(Source::FalsePositive);
    }
    let scene = Scene {
        name: name.to_string(),
        table_z: 0.0,
        epsilon_m: 0.01,
        library: library.clone(),
        layout: layout_for(library, truth),
        target,
        camera: Some(camera.clone()),
        foreground: settings.mask_cell_px.and_then(|cell| {
            let blank = Foreground::for_camera(camera, cell).ok()?;
            Some(Silhouette::new(camera, &blank).render(camera, &boxes))
        }),
    };
    Synthesized { scene, truth: truth.clone(), visible, sources }
}

/// A random structure of `n` primitives drawn from the operator grammar: random operators,
/// positions pulled towards random spots by the planner's own constraints (stability margin,
/// penetration removal, finger clearance), kept only if every prefix passes the exact check.
pub fn random_truth(library: &Library, n: usize, rng: &mut SmallRng, settings: &Settings) -> Option<Truth> {
    let types = library.types();
    for _attempt in 0..200 {
        let layout: Vec<LayoutPrimitive> = (0..n)
            .map(|i| {
                let t = &types[rng.random_range(0..types.len())];
                LayoutPrimitive {
                    id: Name::new(&format!("L{i}")).unwrap_or_else(|e| panic!("layout id: {e}")),
                    type_name: t.name,
                    pose: Pose::identity(),
                }
            })
            .collect();
        let scene = Scene {
            name: "synth".into(),
            table_z: 0.0,
            epsilon_m: 0.01,
            library: library.clone(),
            layout,
            target: Vec::new(),
            camera: None,
            foreground: None,
        };
        let Ok(problem) = Problem::new(&scene, settings) else { continue };
        // Without the hand rule: a bridge the hand cannot build fails its placement below and
        // is drawn again, as before the rule, so the suite stays the scenes that every
        // measurement so far was made on.
        let rules = Rules { hand: None, ..Rules::new(&problem, settings) };
        // Primitives on the table spread around the centre; stacked ones sit near the middle
        // of what carries them, as people build, not at the edge the constraints allow.
        let mut goals: Vec<Goal> = (0..n)
            .map(|_| Goal {
                weight: 1.0,
                xy: STRUCTURE_CENTER + Vector2::new(rng.random_range(-0.06..0.06), rng.random_range(-0.06..0.06)),
            })
            .collect();
        let mut centers: Vec<Vector2<f64>> = goals.iter().map(|g| g.xy).collect();
        // A stacked primitive's offset from the middle of its supports.
        let mut jitter: Vec<Vector2<f64>> = vec![Vector2::zeros(); n];
        let mut state = State::new();
        let mut items: Vec<Item> = Vec::new();
        let mut actions = Vec::new();
        // Grow the structure one operator at a time, keeping only steps after which it stands.
        while !state.is_complete(&problem) {
            let mut grown = None;
            for _try in 0..30 {
                state.items(&problem, &mut items);
                let item = items[rng.random_range(0..items.len())];
                // Stack more often than not, so structures have height and bridges.
                let roll: f64 = rng.random_range(0.0..1.0);
                let order = if roll < 0.4 {
                    [SupportKind::Table, SupportKind::On, SupportKind::Along]
                } else if roll < 0.75 {
                    [SupportKind::On, SupportKind::Along, SupportKind::Table]
                } else {
                    [SupportKind::Along, SupportKind::On, SupportKind::Table]
                };
                for kind in order {
                    actions.clear();
                    state.supports_for(&problem, &rules, item, Some(kind), &mut actions);
                    if !actions.is_empty() {
                        break;
                    }
                }
                let Some(&action) = actions.get(rng.random_range(0..actions.len().max(1))) else { continue };
                let mut next = state.clone();
                next.apply(&problem, action);
                let top = next.z(action.prim) + problem.types[problem.prims[action.prim as usize].ty].size.z / 2.0;
                if top > MAX_HEIGHT_M {
                    continue;
                }
                let supports: Vec<Vector2<f64>> = action.support.supports().map(|b| centers[b as usize]).collect();
                let mut trial = goals.clone();
                let mut trial_jitter = jitter.clone();
                if !supports.is_empty() {
                    let mid = supports.iter().sum::<Vector2<f64>>() / supports.len() as f64;
                    let j = Vector2::new(rng.random_range(-0.004..0.004), rng.random_range(-0.004..0.004));
                    trial[action.prim as usize].xy = mid + j;
                    trial_jitter[action.prim as usize] = j;
                }
                let Ok(mut placement) = place_towards(&problem, settings, &next, &trial, Rigour::Paper) else {
                    continue;
                };
                // What the constraints moved carries what stands on it along: each stacked
                // primitive's goal follows its supports' new places, a few rounds.
                for _ in 0..RECENTRE_ROUNDS {
                    let mut again = trial.clone();
                    for a in &next.steps {
                        if let Some(mid) = placement.middle_of(a.support) {
                            again[a.prim as usize].xy = mid + trial_jitter[a.prim as usize];
                        }
                    }
                    let Ok(moved) = place_towards(&problem, settings, &next, &again, Rigour::Paper) else { break };
                    trial = again;
                    placement = moved;
                }
                let k = next.steps.len();
                if stability::stands(
                    &problem,
                    &next,
                    &placement,
                    k,
                    settings.planner.friction,
                    settings.planner.stability_margin_m,
                ) {
                    goals = trial;
                    jitter = trial_jitter;
                    centers = placement.centers.iter().map(|c| c.xy()).collect();
                    grown = Some(next);
                    break;
                }
            }
            match grown {
                Some(next) => state = next,
                None => break,
            }
        }
        if !state.is_complete(&problem) {
            continue;
        }
        let Ok(placement) = place_towards(&problem, settings, &state, &goals, Rigour::Paper) else { continue };
        let stands = stability::check(
            &problem,
            &state,
            &placement,
            settings.planner.friction,
            settings.planner.stability_margin_m,
            true,
        );
        if stands != Stability::Stands {
            continue;
        }
        // The truth lists primitives in build order: supports become indices into that list.
        let mut built_as = [0u8; crate::problem::MAX_PRIMITIVES];
        for (k, a) in state.steps.iter().enumerate() {
            built_as[a.prim as usize] = k as u8;
        }
        let renumber = |b: u8| built_as[b as usize];
        let prims = state
            .steps
            .iter()
            .map(|a| TruthPrim {
                type_name: problem.types[problem.prims[a.prim as usize].ty].name,
                rotated: a.rotated,
                center: placement.centers[a.prim as usize],
                support: a.support.renamed(renumber),
            })
            .collect();
        return Some(Truth { prims });
    }
    None
}

/// The truth's own build, as the planner's operators: layout primitive `i` is truth
/// primitive `i` (see [`layout_for`]), and a primitive seen upright matches its detection.
/// The yardstick of the benchmark: the planner's rules should admit the truth.
pub fn truth_build(synth: &Synthesized, problem: &Problem) -> State {
    let mut state = State::new();
    for (i, p) in synth.truth.prims.iter().enumerate() {
        let target = synth
            .sources
            .iter()
            .position(|s| *s == Source::Seen(i))
            .and_then(|k| problem.targets.iter().position(|t| t.index == k))
            .map(|t| t as u8);
        state.apply(problem, Action { prim: i as u8, target, rotated: p.rotated, support: p.support });
    }
    state
}

/// A seeded generator for the synthesiser.
pub fn rng(seed: u64) -> SmallRng {
    SmallRng::seed_from_u64(seed)
}

/// The place pose of a truth primitive.
pub fn truth_pose(p: &TruthPrim) -> Pose {
    Pose::new(p.center, Orientation { rotated: p.rotated }.quaternion())
}
