//! BOP results CSV: `scene_id,im_id,obj_id,score,R,t,time`, one estimate per line.
//!
//! `R` is nine numbers (row-major, model → camera) separated by spaces, `t` three numbers
//! in millimetres. The header is optional. All lines must belong to one image.

use copycell_model::InputError;
use nalgebra::{Matrix3, Vector3};

pub const HEADER: [&str; 7] = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"];

/// One parsed line.
#[derive(Clone, Debug, PartialEq)]
pub struct BopEstimate {
    /// 1-based line in the file, for messages.
    pub line: usize,
    pub scene_id: u64,
    pub im_id: u64,
    pub obj_id: u32,
    pub score: f64,
    /// Model → camera rotation, as given (checked to be a proper rotation later).
    pub r: Matrix3<f64>,
    /// Model origin in the camera frame (mm).
    pub t_mm: Vector3<f64>,
}

/// Parses a whole BOP CSV; an empty file, a malformed line or mixed images are errors.
pub fn parse(text: &str) -> Result<Vec<BopEstimate>, InputError> {
    if text.trim().is_empty() {
        return Err(InputError::whole(
            "the file is empty: expected BOP CSV lines scene_id,im_id,obj_id,score,R,t,time",
        ));
    }
    let mut rows: Vec<BopEstimate> = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        let raw = raw.trim();
        if raw.is_empty() {
            continue;
        }
        let fields: Vec<&str> = raw.split(',').map(str::trim).collect();
        if rows.is_empty() && fields.first().is_some_and(|f| f.parse::<f64>().is_err()) {
            // The optional header: only as the first line, and only the standard one.
            if fields != HEADER || line != first_content_line(text) {
                return Err(InputError::line(
                    line,
                    None,
                    format!("unexpected header or text `{}`; the BOP header is `{}`", short(raw), HEADER.join(",")),
                ));
            }
            continue;
        }
        rows.push(parse_line(line, &fields)?);
        let (first, last) = (&rows[0], &rows[rows.len() - 1]);
        if (first.scene_id, first.im_id) != (last.scene_id, last.im_id) {
            return Err(InputError::line(
                line,
                Some("im_id"),
                format!(
                    "estimate for scene {} image {}, but line {} is for scene {} image {}: a file holds the estimates of one image",
                    last.scene_id, last.im_id, first.line, first.scene_id, first.im_id
                ),
            ));
        }
    }
    Ok(rows)
}

fn first_content_line(text: &str) -> usize {
    text.lines().position(|l| !l.trim().is_empty()).map_or(1, |i| i + 1)
}

fn short(s: &str) -> String {
    if s.len() <= 60 {
        s.to_owned()
    } else {
        format!("{}…", &s[..s.char_indices().nth(60).map_or(s.len(), |(i, _)| i)])
    }
}

fn parse_line(line: usize, fields: &[&str]) -> Result<BopEstimate, InputError> {
    if fields.len() < HEADER.len() {
        return Err(InputError::line(
            line,
            None,
            format!("the line is truncated: {} of the {} fields {}", fields.len(), HEADER.len(), HEADER.join(",")),
        ));
    }
    if fields.len() > HEADER.len() {
        return Err(InputError::line(
            line,
            None,
            format!("{} fields, expected {} ({})", fields.len(), HEADER.len(), HEADER.join(",")),
        ));
    }
    let int = |i: usize| -> Result<u64, InputError> {
        fields[i].parse::<u64>().map_err(|_| {
            InputError::line(line, Some(HEADER[i]), format!("`{}` is not a whole number ≥ 0", short(fields[i])))
        })
    };
    let numbers = |i: usize, count: usize| -> Result<Vec<f64>, InputError> {
        let values: Vec<&str> = fields[i].split_whitespace().collect();
        if values.len() != count {
            return Err(InputError::line(line, Some(HEADER[i]), format!("{} numbers, expected {count}", values.len())));
        }
        values
            .iter()
            .map(|v| match v.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                Ok(x) => Err(InputError::line(line, Some(HEADER[i]), format!("{x} is not finite"))),
                Err(_) => Err(InputError::line(line, Some(HEADER[i]), format!("`{}` is not a number", short(v)))),
            })
            .collect()
    };
    let obj_id = int(2)?;
    let obj_id =
        u32::try_from(obj_id).map_err(|_| InputError::line(line, Some("obj_id"), format!("{obj_id} is too large")))?;
    let score = numbers(3, 1)?[0];
    if score < 0.0 {
        return Err(InputError::line(line, Some("score"), format!("{score} is negative; scores lie in [0, 1]")));
    }
    let r = numbers(4, 9)?;
    let t = numbers(5, 3)?;
    numbers(6, 1)?;
    Ok(BopEstimate {
        line,
        scene_id: int(0)?,
        im_id: int(1)?,
        obj_id,
        score,
        r: Matrix3::from_row_slice(&r),
        t_mm: Vector3::new(t[0], t[1], t[2]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROW: &str = "1,1,4,0.9730,1 0 0 0 1 0 0 0 1,-50.5 61.5 622.5,-1";

    #[test]
    fn parses_with_and_without_header() {
        let with = parse(&format!("scene_id,im_id,obj_id,score,R,t,time\n{ROW}\n{ROW}\n")).unwrap();
        let without = parse(&format!("{ROW}\r\n\n{ROW}")).unwrap();
        assert_eq!(with.len(), 2);
        assert_eq!(with[0].obj_id, 4);
        assert_eq!(with[0].t_mm, Vector3::new(-50.5, 61.5, 622.5));
        assert_eq!(with[1].line, 3);
        assert_eq!(without[1].line, 3);
        assert_eq!(with[0].r, Matrix3::identity());
    }

    #[test]
    fn each_bad_input_has_its_own_error() {
        let cases = [
            ("", None, None, "empty"),
            ("  \n\n", None, None, "empty"),
            ("1,1,4,0.97,1 0 0 0 1 0 0 0 1,-50", Some(1), None, "truncated"),
            ("1,1,4,0.97,1 0 0 0 1 0 0 0 1,1 2 3,-1,extra", Some(1), None, "8 fields"),
            ("1,1,4,-0.2,1 0 0 0 1 0 0 0 1,1 2 3,-1", Some(1), Some("score"), "negative"),
            ("1,1,4,0.9,1 0 0 0 1 0 0 0,1 2 3,-1", Some(1), Some("R"), "8 numbers"),
            ("1,1,4,0.9,1 0 0 0 1 0 0 0 1,1 2 NaN,-1", Some(1), Some("t"), "not finite"),
            ("1,1,x,0.9,1 0 0 0 1 0 0 0 1,1 2 3,-1", Some(1), Some("obj_id"), "whole number"),
            (
                "1,1,4,0.9,1 0 0 0 1 0 0 0 1,1 2 3,-1\n1,2,4,0.9,1 0 0 0 1 0 0 0 1,1 2 3,-1",
                Some(2),
                Some("im_id"),
                "one image",
            ),
            ("hello,world\n", Some(1), None, "unexpected header"),
        ];
        for (text, line, field, reason) in cases {
            let e = parse(text).unwrap_err();
            assert_eq!(e.line, line, "{text}: {e}");
            assert_eq!(e.field.as_deref(), field, "{text}: {e}");
            assert!(e.reason.contains(reason), "{text}: {e}");
        }
    }
}
