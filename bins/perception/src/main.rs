//! `perception`: `convert` turns detection files into an `assembly-scene/1` file; `run` is
//! the cell process that publishes each new scene of its inbox on `cell/scene`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use copycell_messages::SceneMsg;
use copycell_model::Scene;
use copycell_perception::convert::{SceneFiles, convert, convert_folder};
use copycell_perception::ingest::IngestSettings;
use copycell_perception::library_file::load_library;
use copycell_perception::service::{Perception, control_reply};
use copycell_process::{default_config_path, exit, init_logging, load_config};
use copycell_transport::channels::SCENE;
use copycell_transport::waitset::{self, CallbackProgression};
use copycell_transport::{CellNode, IceoryxConfig, Publisher, SignalHandling, TransportError, iceoryx2_config};

#[derive(Parser)]
#[command(name = "perception", about = "Perception ingest: pose estimates to world-frame scenes")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Convert target and layout detections into an assembly-scene/1 file.
    Convert(Box<ConvertArgs>),
    /// Run as the cell's perception process: watch the inbox, publish scenes on cell/scene.
    Run {
        #[arg(long, default_value_os_t = default_config_path())]
        config: PathBuf,
    },
}

#[derive(clap::Args)]
struct ConvertArgs {
    /// The object library: objects.toml, a JSON array of entries, or models_info.json.
    #[arg(long)]
    library: PathBuf,
    /// A scene folder instead of the four files: target.csv (or .json), layout.csv (or
    /// .json) and their cameras (default: cell.toml's), or a scene.json.
    #[arg(long, conflicts_with_all = ["target", "target_camera", "target_mask", "layout", "layout_camera"])]
    scene: Option<PathBuf>,
    /// Target detections: BOP CSV, CosyPose predicted_scene.json or assembly-scene/1 (`-`: stdin).
    #[arg(long, required_unless_present = "scene")]
    target: Option<PathBuf>,
    /// camera/1 calibration of the target image.
    #[arg(long)]
    target_camera: Option<PathBuf>,
    /// The target image's foreground mask: a greyscale PGM of its size, above half grey
    /// where the structure shows (needs --target-camera).
    #[arg(long)]
    target_mask: Option<PathBuf>,
    /// Layout detections: BOP CSV, CosyPose JSON, assembly-scene/1, or a JSON array of layout entries.
    #[arg(long, required_unless_present = "scene")]
    layout: Option<PathBuf>,
    /// camera/1 calibration of the layout image (not needed for world-frame JSON).
    #[arg(long)]
    layout_camera: Option<PathBuf>,
    /// Where to write the scene (default: standard output).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Keep estimates scoring at least this (default: cell.toml's).
    #[arg(long)]
    threshold: Option<f64>,
    /// Table height in the world frame, m (default: cell.toml's).
    #[arg(long)]
    table_z: Option<f64>,
    /// Match distance, m (default: cell.toml's).
    #[arg(long)]
    epsilon: Option<f64>,
    /// Scene name (default: cell.toml's perception.scene_name).
    #[arg(long)]
    name: Option<String>,
    /// The cell.toml whose values are the defaults (default: config/cell.toml if present).
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Convert(args) => {
            let ConvertArgs {
                library,
                scene,
                target,
                target_camera,
                target_mask,
                layout,
                layout_camera,
                out,
                threshold,
                table_z,
                epsilon,
                name,
                config,
            } = *args;
            init_logging("perception", "warn");
            let defaults = match defaults(config.as_deref()) {
                Ok(d) => d,
                Err(code) => return code,
            };
            let settings = IngestSettings {
                threshold: threshold.unwrap_or(defaults.threshold),
                table_z: table_z.unwrap_or(defaults.table_z),
                epsilon_m: epsilon.unwrap_or(defaults.epsilon_m),
                name: name.unwrap_or(defaults.name),
            };
            if let Some(code) = check_settings(&settings) {
                return code;
            }
            let scene = load_library(&library, defaults.density, defaults.max_bytes).and_then(|lib| {
                match (scene, target, layout) {
                    (Some(dir), _, _) => {
                        // Without a cell.toml, a folder must carry its own cameras.
                        let (t, l) = defaults
                            .cameras
                            .clone()
                            .unwrap_or_else(|| (dir.join("target-camera.json"), dir.join("layout-camera.json")));
                        convert_folder(&dir, &lib, &settings, &t, &l, defaults.max_bytes)
                    }
                    (None, Some(target), Some(layout)) => {
                        let files = SceneFiles { target, target_camera, target_mask, layout, layout_camera };
                        convert(&files, &lib, &settings, defaults.max_bytes)
                    }
                    _ => Err(copycell_model::InputError::whole("give --scene DIR, or --target and --layout")
                        .in_file(&library)),
                }
            });
            match scene {
                Ok(scene) => write_scene(&scene, out.as_deref()),
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(exit::BAD_INPUT)
                }
            }
        }
        Command::Run { config } => run(&config),
    }
}

struct Defaults {
    threshold: f64,
    table_z: f64,
    epsilon_m: f64,
    name: String,
    density: f64,
    max_bytes: u64,
    /// The configured target and layout cameras, for scene folders without their own.
    cameras: Option<(PathBuf, PathBuf)>,
}

/// `convert`'s defaults: from `--config`, else from `config/cell.toml` if it exists, else built in.
fn defaults(config: Option<&Path>) -> Result<Defaults, ExitCode> {
    let path = config.map(Path::to_path_buf).or_else(|| Some(default_config_path()).filter(|p| p.is_file()));
    Ok(match path {
        Some(path) => {
            let c = load_config(&path)?;
            Defaults {
                threshold: c.perception.score_threshold,
                table_z: c.table.z,
                epsilon_m: c.perception.epsilon_m,
                name: c.perception.scene_name,
                density: c.perception.bop_density_kg_m3,
                max_bytes: c.perception.max_input_bytes,
                cameras: Some((c.perception.target_camera, c.perception.layout_camera)),
            }
        }
        None => Defaults {
            threshold: 0.95,
            table_z: 0.0,
            epsilon_m: 0.01,
            name: "scene".into(),
            density: 700.0,
            max_bytes: 16 << 20,
            cameras: None,
        },
    })
}

fn check_settings(s: &IngestSettings) -> Option<ExitCode> {
    let problem = if !(s.threshold.is_finite() && (0.0..=1.0).contains(&s.threshold)) {
        Some(format!("--threshold {} must lie in [0, 1]", s.threshold))
    } else if !s.table_z.is_finite() {
        Some(format!("--table-z {} is not finite", s.table_z))
    } else if !(s.epsilon_m.is_finite() && s.epsilon_m > 0.0) {
        Some(format!("--epsilon {} must be greater than 0", s.epsilon_m))
    } else {
        copycell_model::library::check_name(&s.name).err().map(|r| format!("--name {r}"))
    };
    problem.map(|p| {
        eprintln!("error: {p}");
        ExitCode::from(exit::BAD_INPUT)
    })
}

fn write_scene(scene: &Scene, out: Option<&Path>) -> ExitCode {
    let mut text = scene.to_json_string();
    text.push('\n');
    let written = match out {
        Some(path) => copycell_config::durable::write_atomic(path, text.as_bytes())
            .map_err(|e| format!("{}: cannot write: {e}", path.display())),
        None => {
            print!("{text}");
            Ok(())
        }
    };
    match written {
        Ok(()) => {
            eprintln!(
                "scene `{}` ({}): {} layout primitives, {} detections",
                scene.name,
                scene.id(),
                scene.layout.len(),
                scene.target.len()
            );
            ExitCode::from(exit::OK)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

/// The cell process: wires [`Perception`] to `cell/scene` and `cell/control`.
fn run(config_path: &Path) -> ExitCode {
    let config = match load_config(config_path) {
        Ok(c) => c,
        Err(code) => return code,
    };
    init_logging("perception", &config.log.level);
    let mut app = match Perception::new(&config) {
        Ok(app) => app,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let ice = match iceoryx2_config(&config) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    match serve(&mut app, &ice, Duration::from_millis(config.perception.inbox_poll_ms)) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

fn serve(app: &mut Perception, ice: &IceoryxConfig, poll: Duration) -> Result<(), TransportError> {
    let node = CellNode::new("perception", ice, SignalHandling::Iceoryx2)?;
    let mut scenes = node.publisher(&SCENE)?;
    let control = node.control_server()?;
    if let Some(scene) = app.restore() {
        tracing::info!("republishing the last scene `{}` ({})", scene.name, scene.id());
        publish(&mut scenes, &scene);
    }
    tracing::info!("watching {} for scenes", app.inbox_dir().display());
    let waitset = node.waitset()?;
    let control_guard = waitset.attach_notification(control.listener())?;
    let tick = waitset.attach_interval(poll)?;
    let mut failure = None;
    let result = waitset.wait_and_process(|id| {
        if id.has_event_from(&control_guard)
            && let Err(e) = control.serve(control_reply)
        {
            tracing::error!("{e}");
        }
        if id.has_event_from(&tick) {
            for scene in app.poll_inbox(Instant::now()) {
                publish(&mut scenes, &scene);
            }
            if let Err(e) = scenes.maintain() {
                failure = Some(e);
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    })?;
    waitset::finish(result, failure)
}

fn publish(scenes: &mut Publisher<SceneMsg>, scene: &Scene) {
    match scenes.publish(|m: &mut SceneMsg| m.fill(scene, scene.id())) {
        Ok(reached) => tracing::info!("published scene `{}` ({}) to {reached} subscriber(s)", scene.name, scene.id()),
        Err(e) => tracing::error!("cannot publish scene `{}`: {e}", scene.name),
    }
}
