//! The transforms file of an `instance` shape: one instance per line, for large counts.
//!
//! # Format
//! Plain text (conventionally `.csv`), one instance per line; blank lines and lines whose
//! first non-blank character is `#` are skipped. A line holds comma-separated numbers
//! (blanks around them are ignored), ten per transform, in the order of a TOML
//! `transform`:
//!
//! ```text
//! # tx, ty, tz,  ax, ay, az, degrees,  sx, sy, sz
//! 1.5, 0, -2,    0, 1, 0, 30,          1, 1, 1
//! ```
//!
//! translation, rotation (axis and angle in degrees; the axis must be non-zero, even for
//! 0 degrees) and per-axis scale (finite, non-zero), applied as scale, then rotation, then
//! translation. A line of `10·k` numbers (`k ≥ 2`) is a moving instance: `k` rigid motion
//! keys equally spaced over the shutter, as a shape's `motion`.
//!
//! Why not a matrix: instances interpolate their motion as scale, rotation and
//! translation (Embree's quaternion motion), which a general matrix (with shear) has no
//! decomposition into. Why parsed here rather than with the `csv` crate: the format has no
//! quoting or headers, and every error names the line and the column of its field.

use super::motion::{check_scale, rotation};
use crate::motion::Trs;
use crate::scene::error::SceneError;
use glam::Vec3;
use std::path::Path;

/// Numbers per transform on a line.
pub(super) const PER_KEY: usize = 10;

/// The instances of a transforms file `path` with contents `text`: per line, its motion
/// keys (one key: a fixed placement), at most `max_keys` per line.
pub(super) fn parse(path: &Path, text: &str, max_keys: usize) -> Result<Vec<Vec<Trs>>, SceneError> {
    let mut instances = Vec::new();
    for (l, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        instances.push(parse_line(path, l + 1, line, max_keys)?);
    }
    if instances.is_empty() {
        return Err(SceneError::invalid(
            path,
            "no transforms: expected one instance per line (tx, ty, tz, ax, ay, az, degrees, sx, sy, sz)",
        ));
    }
    Ok(instances)
}

/// One line's keys; `line_no` is 1-based.
fn parse_line(
    path: &Path,
    line_no: usize,
    line: &str,
    max_keys: usize,
) -> Result<Vec<Trs>, SceneError> {
    // (number, 1-based character column of its field)
    let mut fields = Vec::new();
    let mut col = 1;
    for field in line.split(',') {
        let lead = field.len() - field.trim_start().len();
        let at = col + field[..lead].chars().count();
        let f = field.trim();
        let v: f32 = f.parse().map_err(|_| {
            let found = if f.is_empty() {
                "nothing".to_string()
            } else {
                format!("`{f}`")
            };
            SceneError::at_line(
                path,
                line_no,
                at,
                format!("expected a number, found {found}"),
            )
        })?;
        if !v.is_finite() {
            return Err(SceneError::at_line(
                path,
                line_no,
                at,
                format!("expected a finite number, found {f}"),
            ));
        }
        fields.push((v, at));
        col += field.chars().count() + 1;
    }
    let n = fields.len();
    if n % PER_KEY != 0 || n / PER_KEY > max_keys {
        return Err(SceneError::at_line(
            path,
            line_no,
            1,
            format!(
                "{n} numbers: a line holds {PER_KEY} per transform (tx, ty, tz, ax, ay, az, degrees, sx, sy, sz), 1 to {max_keys} transforms"
            ),
        ));
    }
    fields
        .chunks(PER_KEY)
        .map(|k| {
            let v = |i: usize| k[i].0;
            let rotation = rotation([v(3), v(4), v(5), v(6)])
                .map_err(|e| SceneError::at_line(path, line_no, k[3].1, e))?;
            let scale = Vec3::new(v(7), v(8), v(9));
            check_scale(scale).map_err(|e| SceneError::at_line(path, line_no, k[7].1, e))?;
            Ok(Trs {
                scale,
                rotation,
                translation: Vec3::new(v(0), v(1), v(2)),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        parse(Path::new("t.csv"), text, 4).unwrap_err().to_string()
    }

    #[test]
    fn reads_fixed_and_moving_instances() {
        let text =
            "# header\n\n1, 2, 3, 0, 1, 0, 90, 2, 2, 2\n0,0,0,1,0,0,0,1,1,1, 5,0,0,1,0,0,0,1,1,1\n";
        let inst = parse(Path::new("t.csv"), text, 4).unwrap();
        assert_eq!(inst.len(), 2);
        assert_eq!(inst[0].len(), 1);
        assert_eq!(inst[0][0].translation, Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(inst[0][0].scale, Vec3::splat(2.0));
        let p = inst[0][0].matrix().transform_point3(Vec3::X);
        assert!((p - Vec3::new(1.0, 2.0, 1.0)).length() < 1e-5, "{p}");
        assert_eq!(inst[1].len(), 2);
        assert_eq!(inst[1][1].translation, Vec3::new(5.0, 0.0, 0.0));
    }

    #[test]
    fn errors_name_line_and_column() {
        assert!(
            err("1,2,3,0,1,0,0,1,1,1\n1, 2, x3, 0,1,0,0,1,1,1\n")
                .starts_with("t.csv:2:7: expected a number, found `x3`"),
            "{}",
            err("1,2,3,0,1,0,0,1,1,1\n1, 2, x3, 0,1,0,0,1,1,1\n")
        );
        assert!(err("1,2,3\n").starts_with("t.csv:1:1: 3 numbers"));
        assert!(err("1,2,3,0,0,0,5,1,1,1").starts_with("t.csv:1:7: rotate is"));
        assert!(err("1,2,3,0,1,0,5,1,0,1").starts_with("t.csv:1:15: scale must be"));
        assert!(err("1,2,,0,1,0,5,1,1,1").contains("t.csv:1:5: expected a number, found nothing"));
        assert!(err("# only a comment\n").contains("no transforms"));
    }
}
