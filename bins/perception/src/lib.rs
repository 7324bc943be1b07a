//! Perception ingest: pose-estimator output to world-frame scenes.
//!
//! Inputs are BOP results CSVs ([`bop_csv`]), CosyPose `predicted_scene.json` files
//! ([`cosypose`]) and `assembly-scene/1` JSON, recognised by [`input_file`]. [`ingest`]
//! moves estimates into the world frame, filters them by score, maps them to library types
//! ([`library_file`]) and merges duplicates; [`mask_image`] reads the target image's
//! foreground mask; [`convert`] builds the scene from its files.
//! The running process ([`service`]) takes scenes from its [`inbox`] folder and publishes
//! them on `cell/scene`.

pub mod bop_csv;
pub mod convert;
pub mod cosypose;
pub mod inbox;
pub mod ingest;
pub mod input_file;
pub mod library_file;
pub mod mask_image;
pub mod service;
