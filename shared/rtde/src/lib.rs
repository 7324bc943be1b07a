//! RTDE (Real-Time Data Exchange), protocol version 2, as UR controllers speak it on TCP 30004
//! (`../shared/notes/ur5-rtde.md` has the tables). One codec for both ends: `ur-bridge` is the
//! client, `mock-ur` the controller.
//!
//! - [`package`]: framing (`u16 size`, `u8 type`, payload) and a stream [`package::Framer`]
//!   that refuses a lying size field or an unknown type without panicking;
//! - [`messages`]: the typed packages each way, decoded with exact payload sizes;
//! - [`wire`]: wire types and values, the type UR gives each field name, and recipes;
//! - [`registers`]: the register protocol between `ur-bridge` and its URScript program
//!   (`config/ur5_control.script`, map in `config/ur5_control.md`).
//!
//! Anything malformed is an error: the caller closes the connection, as nothing after a bad
//! package can be trusted.

pub mod messages;
pub mod package;
pub mod registers;
pub mod wire;

pub use messages::{DecodeError, FromController, TextMessage, ToController};
pub use package::{FrameError, Framer, Package, PackageType};
pub use wire::{Recipe, RecipeError, Value, WireType, field_type};

/// The protocol version this codec speaks.
pub const PROTOCOL_VERSION: u16 = 2;
