//! The benchmark suite: structures in the spirit of the paper's A, B and C, and generated
//! scenes, all built from the library of `config/objects.toml`.

use copycell_model::{Library, Name, PrimitiveType};
use nalgebra::{Point3, Vector3};

use crate::settings::Settings;
use crate::synth::{self, Blueprint, STRUCTURE_CENTER, SynthSettings, Synthesized, Truth};

/// The five primitive types of `config/objects.toml`.
pub fn library() -> Library {
    let t = |name: &str, size: [f64; 3], mass_kg: f64, id: u32| PrimitiveType {
        name: Name::new(name).unwrap_or_else(|e| panic!("library name {name}: {e}")),
        size: Vector3::from(size),
        mass_kg,
        bop_obj_id: Some(id),
        model_center: Vector3::zeros(),
    };
    let types = vec![
        t("brick-80", [0.08, 0.04, 0.03], 0.06, 1),
        t("brick-120", [0.12, 0.04, 0.03], 0.09, 2),
        t("cube-40", [0.04, 0.04, 0.04], 0.04, 3),
        t("pillar-60", [0.03, 0.03, 0.06], 0.035, 4),
        t("plate-160", [0.16, 0.06, 0.02], 0.12, 5),
    ];
    Library::new(types).unwrap_or_else(|e| panic!("the bench library: {e}"))
}

/// A: a 2D arch of five primitives, every one in view.
pub fn structure_a(library: &Library) -> Truth {
    let mut b = Blueprint::new(library);
    let left = b.table("pillar-60", false, [0.0, -0.045]);
    let right = b.table("pillar-60", false, [0.0, 0.045]);
    let lintel = b.across("brick-120", true, left, right);
    let beam = b.on("brick-80", true, lintel, [0.0, 0.0]);
    b.on("cube-40", false, beam, [0.0, 0.0]);
    b.truth
}

/// B: two arches, one behind the other, each carrying a cube: eight primitives, the two rear
/// pillars behind the front ones.
pub fn structure_b(library: &Library) -> Truth {
    let mut b = Blueprint::new(library);
    let (front, rear) = two_arches(&mut b);
    b.on("cube-40", false, front, [0.0, 0.02]);
    b.on("cube-40", false, rear, [0.0, -0.02]);
    b.truth
}

/// C: two arches under a deck carrying a tower: eleven primitives; the rear arch (two pillars
/// and its lintel) is hidden behind the front one and under the deck.
pub fn structure_c(library: &Library) -> Truth {
    let mut b = Blueprint::new(library);
    let (front, rear) = two_arches(&mut b);
    let deck = b.across("plate-160", false, rear, front);
    let cube = b.on("cube-40", false, deck, [0.0, 0.0]);
    let beam = b.on("brick-80", false, cube, [0.0, 0.0]);
    let post = b.on("pillar-60", false, beam, [0.0, 0.0]);
    b.on("brick-80", true, post, [0.0, 0.0]);
    b.truth
}

/// Four pillars and two lintels across them, one arch in front (+x) of the other: the base of
/// B and C. Returns the front and rear lintels.
fn two_arches(b: &mut Blueprint) -> (usize, usize) {
    let fl = b.table("pillar-60", false, [0.04, -0.045]);
    let fr = b.table("pillar-60", false, [0.04, 0.045]);
    let rl = b.table("pillar-60", false, [-0.04, -0.045]);
    let rr = b.table("pillar-60", false, [-0.04, 0.045]);
    (b.across("brick-120", true, fl, fr), b.across("brick-120", true, rl, rr))
}

/// The camera the hand-made structures are seen with: in front (+x), 0.55 m away, 21° up,
/// low enough that C's rear lintel shows less than the 30 % a detection needs (the paper's C
/// has 8 of its 11 primitives detected) while B's still shows more.
pub fn front_camera() -> copycell_model::Camera {
    let at = Point3::new(STRUCTURE_CENTER.x, STRUCTURE_CENTER.y, 0.08);
    let el = 21f64.to_radians();
    synth::look_at(at + Vector3::new(el.cos(), 0.0, el.sin()) * 0.55, at)
}

/// One benchmark scene.
#[derive(Clone, Debug)]
pub struct BenchScene {
    pub name: String,
    pub synth: Synthesized,
}

/// The hand-made structures A, B and C, seen by the front camera with the default noise.
pub fn paper_structures() -> Vec<BenchScene> {
    let library = library();
    let settings = SynthSettings { miss_rate: 0.0, ..SynthSettings::default() };
    [("A", structure_a(&library)), ("B", structure_b(&library)), ("C", structure_c(&library))]
        .into_iter()
        .enumerate()
        .map(|(i, (name, truth))| {
            let mut rng = synth::rng(100 + i as u64);
            let synth = synth::synthesize(name, &library, &truth, &front_camera(), &settings, &mut rng);
            BenchScene { name: name.to_string(), synth }
        })
        .collect()
}

/// How many generated scenes the suite holds.
pub const GENERATED: usize = 30;

/// Generated scene `k` of the suite: N from 6 to 20, a random camera; every fifth scene has
/// a false positive and every fifth (offset) an outlier.
pub fn generated(k: usize) -> BenchScene {
    let library = library();
    let n = 6 + (k * 7) % 15;
    let mut rng = synth::rng(1000 + k as u64);
    let settings = Settings::default();
    let truth = synth::random_truth(&library, n, &mut rng, &settings)
        .unwrap_or_else(|| panic!("generated scene {k}: no stable structure of {n} primitives"));
    let synth_settings = SynthSettings {
        false_positives: usize::from(k % 5 == 1),
        outliers: usize::from(k % 5 == 3),
        ..SynthSettings::default()
    };
    let name = format!("gen-{k:02}-n{n}");
    let synth = synth::observe_at_random(&name, &library, &truth, &synth_settings, &mut rng);
    BenchScene { name, synth }
}
