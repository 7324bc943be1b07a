//! The `planner` process of the cell (see `spec/cell.md`).
//!
//! Not built yet: it arrives with issue 3. Until then this crate is an empty library and
//! there is no `planner` binary, so the supervisor reports the process as not built instead
//! of starting something that pretends to work.
