//! Reading TOML into typed values with the failing key's path in the error.

use copycell_model::InputError;

/// Deserialises `text` into `T`; the error names the key (`robot.joint_limits.velocity_rad_s[2]`)
/// and the line.
pub fn from_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, InputError> {
    let line_of =
        |span: Option<std::ops::Range<usize>>| span.map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
    let de = toml::de::Deserializer::parse(text).map_err(|e| InputError {
        line: line_of(e.span()),
        field: None,
        reason: format!("not valid TOML: {}", e.message()),
    })?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        InputError {
            line: line_of(inner.span()),
            field: (path != ".").then_some(path),
            reason: inner.message().to_owned(),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Doc {
        robot: Robot,
    }
    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Robot {
        speeds: Vec<f64>,
    }

    #[test]
    fn names_the_key() {
        let e = from_toml::<Doc>("[robot]\nspeeds = [1.0, \"fast\"]\n").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("robot.speeds[1]"), "{e}");
        assert_eq!(e.line, Some(2));
        let e = from_toml::<Doc>("[robot]\nspeeds = []\nsped = 1\n").unwrap_err();
        assert!(e.reason.contains("unknown field `sped`"), "{e}");
        let e = from_toml::<Doc>("[robot\n").unwrap_err();
        assert!(e.reason.contains("not valid TOML"), "{e}");
    }
}
