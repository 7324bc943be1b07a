//! The UR controller's text protocols, one line per request and per answer, shared by
//! `ur-bridge` (the client) and `mock-ur` (the server):
//!
//! - [`robotiq`]: the Robotiq 2F-85 socket on the controller (TCP 63352): `SET …` and `GET …`;
//! - [`dashboard`]: the dashboard server (TCP 29999): modes, `unlock protective stop`, `play`.
//!
//! Parsing is strict: an unknown word, a value out of range or a line too long is an error
//! naming it, so a server answers it as an error and a client closes the connection.

pub mod dashboard;
pub mod robotiq;

/// The longest line either side accepts (bytes).
pub const MAX_LINE: usize = 256;
