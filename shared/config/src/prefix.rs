//! The iceoryx2 prefix of a cell instance.
//!
//! Every shared-memory file of an instance starts with its prefix, and its state lives in
//! `var/<prefix>/`, so two cells (or two tests) never share a file. A prefix is
//! `[a-z0-9_]+` ending in `_`. The trailing `_` keeps `cell_` apart from `cella_`, but
//! not from `cell_b_`: prefixes in use on one machine must not start one another (the
//! tests use `cct` + 12 hex digits + `_`, all one length).

use std::fmt;

/// The environment variable that overrides `[cell] prefix`.
pub const PREFIX_ENV: &str = "COPYCELL_PREFIX";

/// The longest prefix accepted (iceoryx2 file names must stay short).
const MAX_LEN: usize = 40;

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Prefix(String);

impl Prefix {
    pub fn new(value: &str) -> Result<Prefix, String> {
        if value.len() < 2 || value.len() > MAX_LEN {
            return Err(format!("`{value}` must be 2 to {MAX_LEN} characters long"));
        }
        if let Some(c) = value.chars().find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_')) {
            return Err(format!("`{}` contains {c:?}; a prefix is [a-z0-9_]+ ending in `_`", value.escape_debug()));
        }
        if !value.ends_with('_') {
            return Err(format!("`{value}` must end in `_`, which keeps its files apart from those of longer names"));
        }
        Ok(Prefix(value.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for Prefix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_only_the_grammar() {
        assert!(Prefix::new("copycell_").is_ok());
        assert!(Prefix::new("cc_test_42_").is_ok());
        for bad in ["copycell", "Copy_", "a-b_", "_", "", "x y_", "é_"] {
            assert!(Prefix::new(bad).is_err(), "{bad}");
        }
        assert!(Prefix::new(&"a".repeat(60)).is_err());
    }
}
