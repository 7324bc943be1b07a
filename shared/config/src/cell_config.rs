//! The sections of `cell.toml`, their defaults, and the validation of every value.

use std::path::{Path, PathBuf};

use copycell_geometry::Gripper;
use copycell_model::{FileError, InputError};
use nalgebra::Vector3;
use serde::Deserialize;

use crate::prefix::{PREFIX_ENV, Prefix};
use crate::toml_input::from_toml;

/// Selects the robot backend over `[robot] backend` (`launch.sh --robot`).
pub const BACKEND_ENV: &str = "COPYCELL_ROBOT_BACKEND";
/// Selects the robot host over `[robot] host` (`launch.sh --robot-host`).
pub const HOST_ENV: &str = "COPYCELL_ROBOT_HOST";

/// Values that override `cell.toml`, normally from the environment, so that every process
/// of an instance (started with the same environment) sees the same configuration.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Overrides {
    /// `COPYCELL_PREFIX`
    pub prefix: Option<String>,
    /// `COPYCELL_ROBOT_BACKEND`
    pub robot_backend: Option<String>,
    /// `COPYCELL_ROBOT_HOST`
    pub robot_host: Option<String>,
}

impl Overrides {
    pub fn from_env() -> Overrides {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        Overrides { prefix: var(PREFIX_ENV), robot_backend: var(BACKEND_ENV), robot_host: var(HOST_ENV) }
    }
}

/// A validated `cell.toml`, with every path resolved against the file's folder.
#[derive(Clone, Debug)]
pub struct CellConfig {
    /// The file this configuration was read from.
    pub source: PathBuf,
    /// The instance's prefix (after the `COPYCELL_PREFIX` override).
    pub prefix: Prefix,
    pub cell: CellSection,
    pub table: TableSection,
    pub build_area: BuildAreaSection,
    pub perception: PerceptionSection,
    pub robot: RobotSection,
    pub planner: PlannerSection,
    pub gripper: Gripper,
    pub motion: MotionSection,
    pub restart: RestartSection,
    pub log: LogSection,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CellToml {
    cell: CellSection,
    #[serde(default)]
    table: TableSection,
    #[serde(default)]
    build_area: BuildAreaSection,
    perception: PerceptionSection,
    #[serde(default)]
    robot: RobotSection,
    #[serde(default)]
    planner: PlannerSection,
    #[serde(default)]
    gripper: Gripper,
    #[serde(default)]
    motion: MotionSection,
    #[serde(default)]
    restart: RestartSection,
    #[serde(default)]
    log: LogSection,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellSection {
    /// The iceoryx2 prefix, `[a-z0-9_]+` ending in `_`.
    pub prefix: String,
    /// The iceoryx2 configuration file; prefix settings here override it.
    #[serde(default = "default_iceoryx2_config")]
    pub iceoryx2_config: PathBuf,
    /// The folder holding every instance's state folder (`<var_dir>/<prefix>/`).
    #[serde(default = "default_var_dir")]
    pub var_dir: PathBuf,
}

fn default_iceoryx2_config() -> PathBuf {
    "iceoryx2.toml".into()
}
fn default_var_dir() -> PathBuf {
    "../var".into()
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableSection {
    /// Height of the table top in the world frame (m).
    pub z: f64,
}

impl Default for TableSection {
    fn default() -> Self {
        Self { z: 0.0 }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BuildAreaSection {
    /// Offset from the target structure to where the copy is built (m, world frame).
    pub offset: [f64; 3],
}

impl Default for BuildAreaSection {
    fn default() -> Self {
        Self { offset: [0.0, -0.40, 0.0] }
    }
}

impl BuildAreaSection {
    pub fn offset(&self) -> Vector3<f64> {
        Vector3::from(self.offset)
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionSection {
    /// The object library: `objects.toml`, a JSON array of entries, or a BOP `models_info.json`.
    pub library: PathBuf,
    /// Camera calibration (`camera/1`) of the target image.
    pub target_camera: PathBuf,
    /// Camera calibration (`camera/1`) of the layout image.
    pub layout_camera: PathBuf,
    /// Estimates scoring below this are dropped.
    #[serde(default = "default_threshold")]
    pub score_threshold: f64,
    /// A placed object matches a detection within this distance (m).
    #[serde(default = "default_epsilon")]
    pub epsilon_m: f64,
    /// Density used for the masses of a BOP `models_info.json` library (kg/m³).
    #[serde(default = "default_density")]
    pub bop_density_kg_m3: f64,
    /// How often the inbox is scanned (ms).
    #[serde(default = "default_poll_ms")]
    pub inbox_poll_ms: u64,
    /// A file is taken once its size and time stamp have not changed for this long (ms).
    #[serde(default = "default_settle_ms")]
    pub inbox_settle_ms: u64,
    /// Larger input files are rejected unread (bytes).
    #[serde(default = "default_max_input_bytes")]
    pub max_input_bytes: u64,
    /// The name given to a scene when its input does not name it.
    #[serde(default = "default_scene_name")]
    pub scene_name: String,
}

fn default_threshold() -> f64 {
    0.95
}
fn default_epsilon() -> f64 {
    0.01
}
fn default_density() -> f64 {
    700.0
}
fn default_poll_ms() -> u64 {
    200
}
fn default_settle_ms() -> u64 {
    300
}
fn default_max_input_bytes() -> u64 {
    16 * 1024 * 1024
}
fn default_scene_name() -> String {
    "scene".into()
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// `mock-robot`: simulated arm, gripper and primitives, no TCP.
    Mock,
    /// `ur-bridge` to a real UR5 at `robot.host`.
    Ur,
    /// `ur-bridge` to `mock-ur`, a stand-in controller on loopback.
    UrSim,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Mock => "mock",
            Backend::Ur => "ur",
            Backend::UrSim => "ur-sim",
        }
    }

    pub fn parse(text: &str) -> Option<Backend> {
        [Backend::Mock, Backend::Ur, Backend::UrSim].into_iter().find(|b| b.name() == text)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RobotModel {
    Ur5,
    Ur5e,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    pub backend: Backend,
    pub model: RobotModel,
    pub host: String,
    pub rtde_port: u16,
    pub dashboard_port: u16,
    pub script_port: u16,
    pub gripper_port: u16,
    /// The mocks run their clocks this many times faster (tests); 1 for real time.
    pub time_scale: f64,
    /// The control program `ur-bridge` uploads (relative to cell.toml's folder).
    pub control_script: PathBuf,
    /// How `ur-bridge` drives the gripper.
    pub gripper_io: GripperIo,
    /// The payload the control program declares (kg): the gripper and a primitive.
    pub payload_kg: f64,
    /// Its centre of gravity along the flange's z axis (m).
    pub payload_cog_z_m: f64,
    /// The control program stops when `ur-bridge`'s heartbeat is older than 1 / this (Hz).
    pub watchdog_hz: f64,
    /// `servoj`'s lookahead time (s, 0.03..0.2) and gain (100..2000).
    pub servo_lookahead_s: f64,
    pub servo_gain: f64,
    /// A closing gripper command goes this much narrower than asked, so that the fingers
    /// stall on the primitive and the gripper reports an object (m).
    pub grip_squeeze_m: f64,
    /// With `gripper_io = "tool-outputs"`: the tool digital output that closes the gripper.
    pub tool_output: u8,
    pub joint_limits: JointLimits,
}

/// How `ur-bridge` drives the gripper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GripperIo {
    /// A Robotiq 2F-85 on the controller's Robotiq socket (`gripper_port`): position, force
    /// and object detection.
    Robotiq,
    /// A simple gripper on a tool digital output: closed while the output is high. It has no
    /// sensing, so a closed gripper is taken to hold what it closed on.
    ToolOutputs,
}

impl Default for RobotSection {
    fn default() -> Self {
        Self {
            backend: Backend::Mock,
            model: RobotModel::Ur5,
            host: "127.0.0.1".into(),
            rtde_port: 30004,
            dashboard_port: 29999,
            script_port: 30002,
            gripper_port: 63352,
            time_scale: 1.0,
            control_script: PathBuf::from("ur5_control.script"),
            gripper_io: GripperIo::Robotiq,
            payload_kg: 1.2,
            payload_cog_z_m: 0.06,
            watchdog_hz: 20.0,
            servo_lookahead_s: 0.1,
            servo_gain: 300.0,
            grip_squeeze_m: 0.005,
            tool_output: 0,
            joint_limits: JointLimits::default(),
        }
    }
}

/// Per-joint limits the cell never exceeds; they must lie within the UR5's own.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointLimits {
    pub position_min_rad: [f64; 6],
    pub position_max_rad: [f64; 6],
    pub velocity_rad_s: [f64; 6],
    pub acceleration_rad_s2: [f64; 6],
}

/// The UR5's own joint range (±2π) and speed (π rad/s).
pub const UR5_POSITION_LIMIT: f64 = 2.0 * std::f64::consts::PI;
pub const UR5_VELOCITY_LIMIT: f64 = std::f64::consts::PI;
/// The largest joint acceleration the cell may ask for (rad/s²).
pub const UR5_ACCELERATION_LIMIT: f64 = 15.0;

impl JointLimits {
    /// The limits as a robot side checks a path against them.
    pub fn path_limits(&self) -> copycell_model::PathLimits {
        use copycell_model::JointVector;
        copycell_model::PathLimits {
            position_min: JointVector::from(self.position_min_rad),
            position_max: JointVector::from(self.position_max_rad),
            velocity: JointVector::from(self.velocity_rad_s),
            acceleration: JointVector::from(self.acceleration_rad_s2),
        }
    }
}

impl Default for JointLimits {
    fn default() -> Self {
        Self {
            position_min_rad: [
                -UR5_POSITION_LIMIT,
                -UR5_POSITION_LIMIT,
                -std::f64::consts::PI,
                -UR5_POSITION_LIMIT,
                -UR5_POSITION_LIMIT,
                -UR5_POSITION_LIMIT,
            ],
            position_max_rad: [
                UR5_POSITION_LIMIT,
                UR5_POSITION_LIMIT,
                std::f64::consts::PI,
                UR5_POSITION_LIMIT,
                UR5_POSITION_LIMIT,
                UR5_POSITION_LIMIT,
            ],
            velocity_rad_s: [1.0; 6],
            acceleration_rad_s2: [2.0; 6],
        }
    }
}

/// How motion moves the arm (`[motion]`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionSection {
    /// The arm's URDF (relative to cell.toml's folder): `ur5.urdf` or `ur5e.urdf`, matching
    /// `robot.model`.
    pub urdf: PathBuf,
    /// From the flange to the point between the fingertips, along the tool axis (m).
    pub tcp_offset_m: f64,
    /// Picks and places are approached from, and left to, this far above (m).
    pub approach_height_m: f64,
    /// Every build starts and ends here (rad).
    pub home_q_rad: [f64; 6],
    /// The fingertips never leave this box (m, world frame).
    pub workspace_min_m: [f64; 3],
    pub workspace_max_m: [f64; 3],
    /// Slows every path (0 < s ≤ 1): velocities × s, accelerations × s².
    pub speed_scale: f64,
    /// Fixed things in the cell the arm must not touch (camera stands, fixtures).
    pub obstacles: Vec<ObstacleConfig>,
    /// A path is done when the robot reports it done and every joint is this close to its
    /// last knot (rad).
    pub goal_tolerance_rad: f64,
    /// A command not done within its expected time plus this stops the arm (s).
    pub command_timeout_margin_s: f64,
    /// A gripper move is expected to take this long (s).
    pub gripper_time_s: f64,
    /// The fingers press with at most this force (N).
    pub gripper_force_n: f64,
    /// No robot state for this long while a command runs stops the build (s).
    pub state_timeout_s: f64,
}

/// A fixed box in the cell.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    pub name: String,
    pub center_m: [f64; 3],
    pub half_m: [f64; 3],
}

impl Default for MotionSection {
    fn default() -> Self {
        use std::f64::consts::FRAC_PI_2;
        Self {
            urdf: PathBuf::from("ur5.urdf"),
            tcp_offset_m: 0.15,
            approach_height_m: 0.08,
            home_q_rad: [0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0],
            workspace_min_m: [-0.9, -0.9, -0.005],
            workspace_max_m: [0.9, 0.9, 0.9],
            speed_scale: 1.0,
            obstacles: Vec::new(),
            goal_tolerance_rad: 0.01,
            command_timeout_margin_s: 2.0,
            gripper_time_s: 1.5,
            gripper_force_n: 20.0,
            state_timeout_s: 0.5,
        }
    }
}

impl MotionSection {
    fn validate(&self, limits: &JointLimits) -> Result<(), InputError> {
        if !self.urdf.is_file() {
            return Err(InputError::field(
                "motion.urdf",
                format!("{} does not exist or is not a file", self.urdf.display()),
            ));
        }
        positive("motion.tcp_offset_m", self.tcp_offset_m)?;
        positive("motion.approach_height_m", self.approach_height_m)?;
        positive("motion.goal_tolerance_rad", self.goal_tolerance_rad)?;
        positive("motion.command_timeout_margin_s", self.command_timeout_margin_s)?;
        positive("motion.gripper_time_s", self.gripper_time_s)?;
        positive("motion.gripper_force_n", self.gripper_force_n)?;
        positive("motion.state_timeout_s", self.state_timeout_s)?;
        for i in 0..3 {
            let (lo, hi) = (self.workspace_min_m[i], self.workspace_max_m[i]);
            finite(&format!("motion.workspace_min_m[{i}]"), lo)?;
            finite(&format!("motion.workspace_max_m[{i}]"), hi)?;
            if lo >= hi {
                return Err(InputError::field(
                    format!("motion.workspace_max_m[{i}]"),
                    format!("{hi} is not above workspace_min_m[{i}] ({lo})"),
                ));
            }
        }
        if !(self.speed_scale.is_finite() && self.speed_scale > 0.0 && self.speed_scale <= 1.0) {
            return Err(InputError::field("motion.speed_scale", format!("{} must lie in (0, 1]", self.speed_scale)));
        }
        for (i, q) in self.home_q_rad.iter().enumerate() {
            let key = format!("motion.home_q_rad[{i}]");
            finite(&key, *q)?;
            if *q < limits.position_min_rad[i] || *q > limits.position_max_rad[i] {
                return Err(InputError::field(key, format!("{q} lies outside robot.joint_limits")));
            }
        }
        for (n, o) in self.obstacles.iter().enumerate() {
            if o.name.trim().is_empty() {
                return Err(InputError::field(format!("motion.obstacles[{n}].name"), "is empty"));
            }
            for i in 0..3 {
                finite(&format!("motion.obstacles[{n}].center_m[{i}]"), o.center_m[i])?;
                positive(&format!("motion.obstacles[{n}].half_m[{i}]"), o.half_m[i])?;
            }
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Search {
    Mcts,
    Random,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Reward {
    Dense,
    Sparse,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerSection {
    pub seed: u64,
    /// The rollout budget; the cell never plans against a time limit.
    pub max_rollouts: u64,
    pub search: Search,
    pub reward: Reward,
    /// Guidance favours operators on detected primitives.
    pub guided: bool,
    pub penetration_removal: bool,
    /// The centre of mass lies at least this far inside every support region (m).
    pub stability_margin_m: f64,
    /// A bridge rests on each of its two supports over at least this length (m).
    pub min_contact_m: f64,
    /// Coulomb friction between primitives, and with the table, in the exact static check.
    pub friction: f64,
    /// Every intermediate structure of the build order must stand, not only the final one.
    pub check_prefixes: bool,
    /// Keep the open fingers clear of the primitives already placed.
    pub gripper_clearance: bool,
    /// With `gripper_clearance`, keep the palm above the fingers (`[gripper] palm_m`) clear too.
    pub palm_clearance: bool,
    /// With `gripper_clearance`, the hand and the primitive it holds come straight down onto
    /// each place from this high: that column stays clear of what is built before (m; 0 checks
    /// the hand at the place only). Motion's `approach_height_m` may not exceed it.
    pub descent_clearance_m: f64,
    /// An estimate whose roll or pitch exceeds this is an outlier (degrees).
    pub max_tilt_deg: f64,
    /// Once a valid plan exists, stop after this many rollouts without one matching more
    /// detections (0: never). A tidier plan, or one contradicting the image less, does not
    /// count: `evidence_patience_rollouts` waits for those.
    pub patience_rollouts: u64,
    /// Negative evidence, when the scene has a camera: an inferred primitive the camera would
    /// see more of than this fraction (of its projected area) contradicts the image, as it
    /// would have been detected. Among plans matching as many detections, fewer contradictions
    /// win, and a plan with one does not stop the search. 1 turns it off.
    pub inferred_visible_max: f64,
    /// Positive evidence: a matched primitive the camera would see less than this fraction of
    /// in the plan (something the plan puts in front hides it) contradicts the image too, as
    /// it was seen. 0 turns it off.
    pub detected_visible_min: f64,
    /// How contradictions enter the search's reward: each costs this many matched
    /// detections' worth (dense reward: `(matched − penalty × contradictions) / detections`,
    /// at least 0; sparse: 1 only with every detection matched and no contradiction). 0 keeps
    /// them out of the reward; they still rank plans and still keep the search going.
    pub contradiction_penalty: f64,
    /// Once a plan matches every detection that can be matched, stop after this many
    /// rollouts without one contradicting the image less (0: only `patience_rollouts`). The
    /// image may contradict every plan: a detector also misses primitives in plain view.
    pub evidence_patience_rollouts: u64,
    /// Once a plan matches every detection that can be matched without contradicting the
    /// image, go on for up to this many rollouts for one as good whose stacked primitives sit
    /// nearer the middle of what carries them, as people build (0, the default: stop at the
    /// first). Stops early when every one sits within the match tolerance of it.
    pub refine_rollouts: u64,
    /// Once the search stops, at most this many neighbouring builds placed to polish the
    /// best: an inferred primitive turned, two of different types swapped, a column of
    /// inferred ones restacked in another order, one split into two as tall or two merged,
    /// or a primitive resting on other supports, keeping a neighbour that explains the image
    /// better, or as well and is tidier (0: off). The limit holds for each plan polished.
    pub polish_moves: u64,
    /// Polish the search's runner-up too (the best plan before its last), and keep the better
    /// of the two polished plans: the runner-up is often another structure, whose neighbours
    /// the best's do not reach.
    pub polish_runner_up: bool,
    /// Polish this many of the bests before the runner-up too (the search's and the
    /// polish's own, most recent first), each with a budget of `polish_moves`, and keep the
    /// best plan of all (0: off). Climbing from a worse build passes through neighbours the
    /// best beats, and reaches builds a climb from the best cannot.
    pub polish_earlier_bests: u64,
    /// Polish the earlier bests only when the best plan infers at least this many
    /// primitives: with few hidden, the best and the runner-up already reach the copy.
    pub polish_earlier_min_inferred: u64,
    /// Stop polishing earlier bests once this many neighbours not met before have been
    /// judged for them: what bounds their time (placing, judging and fitting a neighbour is
    /// most of it; one met before is only ranked again, and counts against `polish_moves`).
    pub polish_earlier_judged: u64,
    /// Let the polish move a hidden primitive that carries nothing onto any other support,
    /// at any height, turned either way, not only onto supports at the same height (false:
    /// only those): the rollout that placed it put it where no detection needed it, often
    /// on the table, where the mask shows it bridging two detected primitives.
    pub polish_relocate: bool,
    /// With a foreground mask, fit to it up to this many of the search's candidates that
    /// match as many detections as the best but contradict the image more (their hidden
    /// primitives often only out of place), and polish the best that then beats it as well,
    /// keeping the better of the two plans (0: off).
    pub search_fits: u64,
    /// Of plans that match as many detections with as few contradictions, the tidier wins:
    /// its stacked primitives nearer the middle of their supports and its matched ones
    /// nearer their detections (summed squares, m²), plus this much for each whole inferred
    /// primitive the camera would see (m² per unit of visible fraction; 0, or
    /// `inferred_visible_max` 1, leaves visibility out of the ranking).
    pub inferred_seen_cost_m2: f64,
    /// Use the scene's foreground mask, when it has one: each plan's silhouette is judged
    /// against it (a solid patch where they disagree contradicts the image); inferred
    /// primitives that neither carry nor rest on a detection go first where they would
    /// explain the structure's cells no detected primitive covers; and the polish's
    /// neighbours and the final plan have each inferred primitive moved to where the part of
    /// it the camera would see best matches the mask, a move kept only if the plan still
    /// stands, matches as many detections and contradicts the image no more.
    pub use_foreground_mask: bool,
    /// With a foreground mask, each cell where a plan's silhouette and the mask disagree
    /// costs this much untidiness (m²): of plans that explain the detections equally well,
    /// the one whose hidden primitives show where the mask does wins.
    pub foreground_cost_m2: f64,
    /// With a foreground mask, the mask alone says whether an inferred primitive the camera
    /// would plainly see contradicts the image: where the mask shows the structure, the pose
    /// estimator missed a primitive that is there (estimators miss some in plain view); where
    /// it shows table, the primitive leaves a solid patch, which contradicts the image. False
    /// counts a plainly visible inferred primitive as a contradiction even where the mask
    /// shows one. Without a mask, `inferred_visible_max` always holds.
    pub mask_overrules_visibility: bool,
    /// Threads that place, judge and fit the polish's neighbours (at least 1); with two or
    /// more, the candidates the search sets aside are fitted on one of their own while it
    /// goes on. The plan is the same, bit for bit, whatever the number: only its time
    /// depends on it.
    pub threads: usize,
}

impl Default for PlannerSection {
    fn default() -> Self {
        Self {
            seed: 0,
            max_rollouts: 20_000,
            search: Search::Mcts,
            reward: Reward::Dense,
            guided: true,
            penetration_removal: true,
            stability_margin_m: 0.004,
            min_contact_m: 0.012,
            friction: 0.5,
            check_prefixes: true,
            gripper_clearance: true,
            palm_clearance: true,
            descent_clearance_m: 0.08,
            max_tilt_deg: 10.0,
            patience_rollouts: 5000,
            inferred_visible_max: 0.5,
            detected_visible_min: 0.2,
            contradiction_penalty: 0.5,
            evidence_patience_rollouts: 600,
            refine_rollouts: 0,
            polish_moves: 300,
            polish_runner_up: true,
            polish_earlier_bests: 6,
            polish_earlier_min_inferred: 4,
            polish_earlier_judged: 300,
            polish_relocate: true,
            search_fits: 10,
            inferred_seen_cost_m2: 1e-3,
            use_foreground_mask: true,
            foreground_cost_m2: 5e-5,
            mask_overrules_visibility: true,
            threads: 2,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RestartSection {
    /// The first restart waits this long (ms); each further one waits twice as long.
    pub initial_backoff_ms: u64,
    /// The backoff never grows beyond this (ms).
    pub max_backoff_ms: u64,
    /// At most this many restarts of one process within `window_s`; then it is given up.
    pub max_restarts: u32,
    pub window_s: u64,
    /// A process that ran this long without crashing starts again from the first backoff (s).
    pub stable_after_s: u64,
    /// On shutdown: SIGINT, wait this long (ms), then SIGTERM …
    pub stop_grace_ms: u64,
    /// … wait this long (ms), then SIGKILL.
    pub term_grace_ms: u64,
}

impl Default for RestartSection {
    fn default() -> Self {
        Self {
            initial_backoff_ms: 100,
            max_backoff_ms: 5_000,
            max_restarts: 10,
            window_s: 60,
            stable_after_s: 30,
            stop_grace_ms: 3_000,
            term_grace_ms: 2_000,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogSection {
    /// A process log is rotated when it reaches this size (bytes).
    pub max_bytes: u64,
    /// How many rotated logs are kept (`<name>.log.1` …).
    pub keep: u32,
    /// The default tracing filter of every process (`RUST_LOG` overrides it).
    pub level: String,
}

impl Default for LogSection {
    fn default() -> Self {
        Self { max_bytes: 10 * 1024 * 1024, keep: 3, level: "info".into() }
    }
}

impl CellConfig {
    /// Reads, validates and resolves a `cell.toml`, applying the environment's overrides.
    pub fn load(path: &Path) -> Result<CellConfig, FileError> {
        let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, &e))?;
        CellConfig::from_str(&text, path, &Overrides::from_env())
    }

    /// Like [`CellConfig::load`], from text; `path` resolves relative paths and names errors.
    pub fn from_str(text: &str, path: &Path, overrides: &Overrides) -> Result<CellConfig, FileError> {
        let mut raw: CellToml = from_toml(text).map_err(|e| e.in_file(path))?;
        let env_error =
            |var: &str, r: String| InputError::whole(format!("environment variable {var}: {r}")).in_file(path);
        if let Some(b) = &overrides.robot_backend {
            raw.robot.backend =
                Backend::parse(b).ok_or_else(|| env_error(BACKEND_ENV, format!("`{b}` is not mock, ur or ur-sim")))?;
        }
        if let Some(h) = &overrides.robot_host {
            raw.robot.host = h.clone();
        }
        let prefix_override = overrides.prefix.as_deref();
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let resolve = |p: &Path| normalize(&if p.is_absolute() { p.to_path_buf() } else { base.join(p) });
        let prefix = match prefix_override {
            Some(p) => Prefix::new(p).map_err(|r| env_error(PREFIX_ENV, r))?,
            None => Prefix::new(&raw.cell.prefix).map_err(|r| InputError::field("cell.prefix", r).in_file(path))?,
        };
        let mut config = CellConfig {
            source: path.to_path_buf(),
            prefix,
            cell: raw.cell,
            table: raw.table,
            build_area: raw.build_area,
            perception: raw.perception,
            robot: raw.robot,
            planner: raw.planner,
            gripper: raw.gripper,
            motion: raw.motion,
            restart: raw.restart,
            log: raw.log,
        };
        config.motion.urdf = resolve(&config.motion.urdf);
        config.robot.control_script = resolve(&config.robot.control_script);
        config.cell.iceoryx2_config = resolve(&config.cell.iceoryx2_config);
        config.cell.var_dir = resolve(&config.cell.var_dir);
        config.perception.library = resolve(&config.perception.library);
        config.perception.target_camera = resolve(&config.perception.target_camera);
        config.perception.layout_camera = resolve(&config.perception.layout_camera);
        config.validate().map_err(|e| e.in_file(path))?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), InputError> {
        let file = |key: &str, p: &Path| {
            if p.is_file() {
                Ok(())
            } else {
                Err(InputError::field(key, format!("{} does not exist or is not a file", p.display())))
            }
        };
        file("cell.iceoryx2_config", &self.cell.iceoryx2_config)?;
        file("perception.library", &self.perception.library)?;
        file("perception.target_camera", &self.perception.target_camera)?;
        file("perception.layout_camera", &self.perception.layout_camera)?;

        finite("table.z", self.table.z)?;
        for (i, v) in self.build_area.offset.iter().enumerate() {
            finite(&format!("build_area.offset[{i}]"), *v)?;
        }

        let p = &self.perception;
        if !(p.score_threshold.is_finite() && (0.0..=1.0).contains(&p.score_threshold)) {
            return Err(InputError::field(
                "perception.score_threshold",
                format!("{} must lie in [0, 1]", p.score_threshold),
            ));
        }
        positive("perception.epsilon_m", p.epsilon_m)?;
        positive("perception.bop_density_kg_m3", p.bop_density_kg_m3)?;
        at_least("perception.inbox_poll_ms", p.inbox_poll_ms, 10)?;
        at_least("perception.max_input_bytes", p.max_input_bytes, 1024)?;
        copycell_model::library::check_name(&p.scene_name)
            .map_err(|r| InputError::field("perception.scene_name", r))?;

        let r = &self.robot;
        if r.host.trim().is_empty() {
            return Err(InputError::field("robot.host", "is empty"));
        }
        for (key, port) in [
            ("robot.rtde_port", r.rtde_port),
            ("robot.dashboard_port", r.dashboard_port),
            ("robot.script_port", r.script_port),
            ("robot.gripper_port", r.gripper_port),
        ] {
            if port == 0 {
                return Err(InputError::field(key, "port 0 is not a port"));
            }
        }
        positive("robot.time_scale", r.time_scale)?;
        non_negative("robot.payload_kg", r.payload_kg)?;
        // A UR5 carries at most 5 kg.
        if r.payload_kg > 5.0 {
            return Err(InputError::field(
                "robot.payload_kg",
                format!("{} kg is more than a UR5 carries (5 kg)", r.payload_kg),
            ));
        }
        if !(r.payload_cog_z_m.is_finite() && r.payload_cog_z_m.abs() <= 0.5) {
            return Err(InputError::field("robot.payload_cog_z_m", "must lie within ±0.5 m of the flange"));
        }
        // At most half a CB3's 125 Hz: a heartbeat or two late never stops the program.
        if !(r.watchdog_hz.is_finite() && (2.0..=62.5).contains(&r.watchdog_hz)) {
            return Err(InputError::field("robot.watchdog_hz", "must lie in 2..=62.5 Hz (half a CB3's control rate)"));
        }
        if !(0.03..=0.2).contains(&r.servo_lookahead_s) {
            return Err(InputError::field("robot.servo_lookahead_s", "servoj takes 0.03..=0.2 s"));
        }
        if !(100.0..=2000.0).contains(&r.servo_gain) {
            return Err(InputError::field("robot.servo_gain", "servoj takes 100..=2000"));
        }
        if !(r.grip_squeeze_m.is_finite() && (0.0..=0.02).contains(&r.grip_squeeze_m)) {
            return Err(InputError::field("robot.grip_squeeze_m", "must lie in 0..=0.02 m"));
        }
        if r.tool_output > 1 {
            return Err(InputError::field("robot.tool_output", "a UR5 has tool outputs 0 and 1"));
        }
        r.joint_limits.validate()?;

        let pl = &self.planner;
        if pl.threads == 0 {
            return Err(InputError::field("planner.threads", "must be at least 1"));
        }
        if pl.max_rollouts == 0 {
            return Err(InputError::field("planner.max_rollouts", "must be at least 1"));
        }
        non_negative("planner.stability_margin_m", pl.stability_margin_m)?;
        positive("planner.min_contact_m", pl.min_contact_m)?;
        non_negative("planner.friction", pl.friction)?;
        non_negative("planner.inferred_seen_cost_m2", pl.inferred_seen_cost_m2)?;
        non_negative("planner.foreground_cost_m2", pl.foreground_cost_m2)?;
        non_negative("planner.descent_clearance_m", pl.descent_clearance_m)?;
        if pl.gripper_clearance && self.motion.approach_height_m > pl.descent_clearance_m + 1e-9 {
            return Err(InputError::field(
                "motion.approach_height_m",
                format!(
                    "{} is above planner.descent_clearance_m ({}): the planner keeps only that much clear above each place",
                    self.motion.approach_height_m, pl.descent_clearance_m
                ),
            ));
        }
        if !(pl.inferred_visible_max.is_finite() && pl.inferred_visible_max > 0.0 && pl.inferred_visible_max <= 1.0) {
            return Err(InputError::field(
                "planner.inferred_visible_max",
                format!("{} must lie in (0, 1]", pl.inferred_visible_max),
            ));
        }
        if !(pl.detected_visible_min.is_finite() && (0.0..1.0).contains(&pl.detected_visible_min)) {
            return Err(InputError::field(
                "planner.detected_visible_min",
                format!("{} must lie in [0, 1)", pl.detected_visible_min),
            ));
        }
        if !(pl.contradiction_penalty.is_finite() && (0.0..=1.0).contains(&pl.contradiction_penalty)) {
            return Err(InputError::field(
                "planner.contradiction_penalty",
                format!("{} must lie in [0, 1]", pl.contradiction_penalty),
            ));
        }
        if !(pl.max_tilt_deg.is_finite() && (0.0..=90.0).contains(&pl.max_tilt_deg)) {
            return Err(InputError::field("planner.max_tilt_deg", format!("{} must lie in [0, 90]", pl.max_tilt_deg)));
        }
        self.gripper.check().map_err(|(key, reason)| InputError::field(format!("gripper.{key}"), reason))?;
        self.motion.validate(&self.robot.joint_limits)?;

        let s = &self.restart;
        at_least("restart.initial_backoff_ms", s.initial_backoff_ms, 1)?;
        if s.max_backoff_ms < s.initial_backoff_ms {
            return Err(InputError::field(
                "restart.max_backoff_ms",
                format!("{} is below restart.initial_backoff_ms ({})", s.max_backoff_ms, s.initial_backoff_ms),
            ));
        }
        at_least("restart.window_s", s.window_s, 1)?;

        at_least("log.max_bytes", self.log.max_bytes, 4096)?;
        if self.log.level.trim().is_empty() {
            return Err(InputError::field("log.level", "is empty (use e.g. \"info\")"));
        }
        Ok(())
    }

    /// The instance's state folder, `var/<prefix>/`.
    pub fn instance_dir(&self) -> PathBuf {
        self.cell.var_dir.join(self.prefix.as_str())
    }
    pub fn inbox_dir(&self) -> PathBuf {
        self.instance_dir().join("inbox")
    }
    pub fn rejected_dir(&self) -> PathBuf {
        self.instance_dir().join("rejected")
    }
    /// Inbox files that became scenes are moved here.
    pub fn accepted_dir(&self) -> PathBuf {
        self.instance_dir().join("accepted")
    }
    pub fn state_dir(&self) -> PathBuf {
        self.instance_dir().join("state")
    }
    pub fn log_dir(&self) -> PathBuf {
        self.instance_dir().join("log")
    }
    /// The simulated robot side's world (mock-robot's, or mock-ur's with `--primitives`).
    pub fn mock_world_file(&self) -> PathBuf {
        self.state_dir().join(state_files::MOCK_WORLD)
    }
    /// Each finished build's picture (`<plan id>.svg`).
    pub fn builds_dir(&self) -> PathBuf {
        self.instance_dir().join("builds")
    }
}

impl JointLimits {
    fn validate(&self) -> Result<(), InputError> {
        let key = |name: &str, i: usize| format!("robot.joint_limits.{name}[{i}]");
        for i in 0..6 {
            let (lo, hi) = (self.position_min_rad[i], self.position_max_rad[i]);
            finite(&key("position_min_rad", i), lo)?;
            finite(&key("position_max_rad", i), hi)?;
            if lo >= hi {
                return Err(InputError::field(
                    key("position_max_rad", i),
                    format!("{hi} is not above position_min_rad ({lo})"),
                ));
            }
            if lo < -UR5_POSITION_LIMIT - 1e-9 || hi > UR5_POSITION_LIMIT + 1e-9 {
                return Err(InputError::field(key("position_max_rad", i), "lies beyond the UR5's ±2π joint range"));
            }
            let v = positive(&key("velocity_rad_s", i), self.velocity_rad_s[i])?;
            if v > UR5_VELOCITY_LIMIT + 1e-9 {
                return Err(InputError::field(key("velocity_rad_s", i), format!("{v} exceeds the UR5's π rad/s")));
            }
            let a = positive(&key("acceleration_rad_s2", i), self.acceleration_rad_s2[i])?;
            if a > UR5_ACCELERATION_LIMIT {
                return Err(InputError::field(
                    key("acceleration_rad_s2", i),
                    format!("{a} exceeds {UR5_ACCELERATION_LIMIT} rad/s²"),
                ));
            }
        }
        Ok(())
    }
}

/// Removes `.` and `dir/..` from a path without touching the file system, so that
/// messages show `…/var/x_` rather than `…/config/../var/x_`.
fn normalize(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.components().next_back(), Some(Component::Normal(_))) => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

fn finite(key: &str, v: f64) -> Result<f64, InputError> {
    copycell_model::input_error::finite(key, v)
}

fn positive(key: &str, v: f64) -> Result<f64, InputError> {
    copycell_model::input_error::positive(key, v)
}

fn non_negative(key: &str, v: f64) -> Result<f64, InputError> {
    if v.is_finite() && v >= 0.0 { Ok(v) } else { Err(InputError::field(key, format!("{v} must be zero or more"))) }
}

fn at_least(key: &str, v: u64, min: u64) -> Result<u64, InputError> {
    if v >= min { Ok(v) } else { Err(InputError::field(key, format!("{v} is below the minimum of {min}"))) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The repository's config folder: it has the files `MINIMAL` points at.
    fn folder() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config")
    }

    const MINIMAL: &str = r#"
[cell]
prefix = "cc_unit_"

[perception]
library = "objects.toml"
target_camera = "demo/target-camera.json"
layout_camera = "demo/layout-camera.json"
"#;

    fn load(text: &str) -> Result<CellConfig, FileError> {
        CellConfig::from_str(text, &folder().join("cell.toml"), &Overrides::default())
    }

    #[test]
    fn minimal_config_gets_defaults_and_resolved_paths() {
        let c = load(MINIMAL).unwrap();
        assert_eq!(c.prefix.as_str(), "cc_unit_");
        assert_eq!(c.perception.score_threshold, 0.95);
        assert_eq!(c.robot.backend, Backend::Mock);
        assert_eq!(c.planner.max_rollouts, 20_000);
        assert!(c.perception.library.is_absolute() || c.perception.library.starts_with(folder()));
        assert!(c.instance_dir().ends_with("var/cc_unit_"));
        assert!(!c.instance_dir().to_string_lossy().contains(".."), "{}", c.instance_dir().display());
    }

    #[test]
    fn prefix_override_wins_and_is_checked() {
        let path = folder().join("cell.toml");
        let over = |prefix: Option<&str>, backend: Option<&str>| Overrides {
            prefix: prefix.map(str::to_owned),
            robot_backend: backend.map(str::to_owned),
            robot_host: Some("10.0.0.5".into()),
        };
        let c = CellConfig::from_str(MINIMAL, &path, &over(Some("cc_env_"), Some("ur-sim"))).unwrap();
        assert_eq!(c.prefix.as_str(), "cc_env_");
        assert_eq!(c.robot.backend, Backend::UrSim);
        assert_eq!(c.robot.host, "10.0.0.5");
        let e = CellConfig::from_str(MINIMAL, &path, &over(Some("Bad"), None)).unwrap_err();
        assert!(e.to_string().contains(PREFIX_ENV), "{e}");
        let e = CellConfig::from_str(MINIMAL, &path, &over(None, Some("robot"))).unwrap_err();
        assert!(e.to_string().contains(BACKEND_ENV), "{e}");
    }

    #[test]
    fn motion_settings_are_checked() {
        let c = load(MINIMAL).unwrap();
        assert!(c.motion.urdf.is_file(), "{}", c.motion.urdf.display());
        assert_eq!(c.motion.speed_scale, 1.0);
        let cases = [
            ("[motion]\nurdf = \"missing.urdf\"\n", "motion.urdf", "does not exist"),
            ("[motion]\nspeed_scale = 0.0\n", "motion.speed_scale", "(0, 1]"),
            (
                "[motion]\nworkspace_min_m = [0.5, 0.0, 0.0]\nworkspace_max_m = [0.4, 1.0, 1.0]\n",
                "motion.workspace_max_m[0]",
                "not above",
            ),
            ("[motion]\nhome_q_rad = [0.0, 0.0, 4.0, 0.0, 0.0, 0.0]\n", "motion.home_q_rad[2]", "joint_limits"),
            (
                "[[motion.obstacles]]\nname = \"stand\"\ncenter_m = [0.9, 0.0, 0.4]\nhalf_m = [0.03, 0.0, 0.4]\n",
                "motion.obstacles[0].half_m[1]",
                "",
            ),
        ];
        for (extra, key, reason) in cases {
            let e = load(&format!("{MINIMAL}{extra}")).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains(reason), "{extra}: {e}");
        }
        let ok = load(&format!(
            "{MINIMAL}[[motion.obstacles]]\nname = \"stand\"\ncenter_m = [0.9, 0.0, 0.4]\nhalf_m = [0.03, 0.03, 0.4]\n"
        ))
        .unwrap();
        assert_eq!(ok.motion.obstacles.len(), 1);
    }

    #[test]
    fn errors_name_file_key_and_reason() {
        let cases = [
            (MINIMAL.replace("cc_unit_", "cc-unit"), "cell.prefix", "contains"),
            (format!("{MINIMAL}score_threshold = 1.5\n"), "perception.score_threshold", "[0, 1]"),
            (format!("{MINIMAL}[robot]\nbackend = \"real\"\n"), "robot.backend", "unknown variant"),
            (
                format!("{MINIMAL}[robot.joint_limits]\nvelocity_rad_s = [1, 1, 1, 1, 1, 4]\n"),
                "robot.joint_limits.velocity_rad_s[5]",
                "exceeds",
            ),
            (
                format!("{MINIMAL}[restart]\ninitial_backoff_ms = 500\nmax_backoff_ms = 100\n"),
                "restart.max_backoff_ms",
                "below",
            ),
            (MINIMAL.replace("objects.toml", "missing.toml"), "perception.library", "does not exist"),
            (format!("{MINIMAL}[table]\nz = 0.0\nheight = 1\n"), "table.height", "unknown field `height`"),
            (format!("{MINIMAL}[planner]\nforeground_cost_m2 = -1e-5\n"), "planner.foreground_cost_m2", "zero or more"),
            (format!("{MINIMAL}[planner]\nthreads = 0\n"), "planner.threads", "at least 1"),
            (
                format!("{MINIMAL}[planner]\ninferred_seen_cost_m2 = -0.001\n"),
                "planner.inferred_seen_cost_m2",
                "zero or more",
            ),
        ];
        for (text, key, reason) in cases {
            let e = load(&text).unwrap_err();
            assert_eq!(e.error.field.as_deref(), Some(key), "{e}");
            assert!(e.error.reason.contains(reason), "{e}");
            assert!(e.to_string().contains("cell.toml"), "{e}");
        }
        let e = load(&format!("{MINIMAL}[nonsense]\n")).unwrap_err();
        assert!(e.to_string().contains("unknown field `nonsense`"), "{e}");
    }

    #[test]
    fn the_shipped_config_is_valid() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/cell.toml");
        let c = CellConfig::from_str(&std::fs::read_to_string(&path).unwrap(), &path, &Overrides::default()).unwrap();
        assert_eq!(c.prefix.as_str(), "copycell_");
    }
}

/// The files several processes share in `var/<prefix>/state/`, named once.
pub mod state_files {
    /// The build in progress: motion writes the scene first, then the plan.
    pub const BUILD_PLAN: &str = "build-plan.json";
    pub const BUILD_SCENE: &str = "build-scene.json";
    /// A simulated robot side's primitives (`copycell-mock-world/1`).
    pub const MOCK_WORLD: &str = "mock-world.json";
}
