//! ROS map_server maps: a flat YAML and a PGM image (P5 binary or P2 ASCII).

use super::ImportError;
use super::text::{check_cell, checked_size};
use crate::world::GridSpec;
use crate::world::limits::MAX_COORDINATE;

/// The keys of a map_server YAML that culdesac reads.
#[derive(Debug, Clone, PartialEq)]
pub struct RosMapYaml {
    /// The image file, relative to the YAML's folder.
    pub image: String,
    /// Metres per pixel.
    pub resolution: f64,
    /// Pose `[x, y, yaw]` of the lower-left pixel's lower-left corner.
    pub origin: [f64; 3],
    /// Whether white means occupied (`negate: 1`).
    pub negate: bool,
    /// Occupancy above which a pixel is occupied (default 0.65).
    pub occupied_thresh: f64,
    /// Occupancy below which a pixel is free (default 0.196).
    pub free_thresh: f64,
}

/// Parses the flat `key: value` YAML map_server reads. `image`, `resolution`
/// and `origin` are required; `negate` (0, 1, true, false) defaults to 0,
/// `occupied_thresh` to 0.65 and `free_thresh` to 0.196 (map_saver's values);
/// `mode` may be `trinary` or `scale` (the same for us); other keys are ignored.
pub fn parse_ros_yaml(text: &str) -> Result<RosMapYaml, ImportError> {
    let mut image = None;
    let mut resolution = None;
    let mut origin = None;
    let mut yaml = RosMapYaml {
        image: String::new(),
        resolution: 0.0,
        origin: [0.0; 3],
        negate: false,
        occupied_thresh: 0.65,
        free_thresh: 0.196,
    };
    let mut seen: Vec<String> = Vec::new();
    let mut thresh_lines = (0, 0);
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = strip_comment(raw);
        if l.trim().is_empty() || l.trim() == "---" {
            continue;
        }
        if l.starts_with([' ', '\t', '-']) {
            return Err(ImportError::YamlSyntax {
                line,
                message: "nested values are not supported: map_server's YAML is flat `key: value` lines (write origin as [x, y, yaw])".into(),
            });
        }
        let (key, value) = l.split_once(':').ok_or_else(|| ImportError::YamlSyntax {
            line,
            message: format!("expected `key: value`, got {:?}", raw.trim()),
        })?;
        let key = key.trim();
        if seen.iter().any(|k| k == key) {
            return Err(ImportError::YamlSyntax {
                line,
                message: format!("the key `{key}` appears twice"),
            });
        }
        seen.push(key.to_string());
        let value = unquote(value.trim());
        if value.is_empty() {
            return Err(ImportError::YamlSyntax {
                line,
                message: format!(
                    "`{key}` has no value on its line: map_server's YAML is flat `key: value` lines (write origin as [x, y, yaw])"
                ),
            });
        }
        let bad = |message: String| ImportError::BadValue {
            line,
            key: key.to_string(),
            message,
        };
        match key {
            "image" => image = Some(value.to_string()),
            "resolution" => {
                let r = number(value).map_err(&bad)?;
                resolution = Some(check_cell(r).map_err(&bad)?);
            }
            "origin" => origin = Some(pose(value).map_err(&bad)?),
            "negate" => {
                yaml.negate = match value {
                    "0" | "false" | "False" => false,
                    "1" | "true" | "True" => true,
                    _ => return Err(bad(format!("expected 0 or 1, got {value:?}"))),
                }
            }
            "occupied_thresh" | "free_thresh" => {
                let t = number(value).map_err(&bad)?;
                if !(0.0..=1.0).contains(&t) {
                    return Err(bad(format!("a threshold is between 0 and 1, got {t}")));
                }
                if key == "free_thresh" {
                    yaml.free_thresh = t;
                    thresh_lines.1 = line;
                } else {
                    yaml.occupied_thresh = t;
                    thresh_lines.0 = line;
                }
            }
            "mode" if !matches!(value, "trinary" | "scale") => {
                return Err(bad(format!(
                    "only the trinary and scale modes are supported, got {value:?}"
                )));
            }
            _ => {}
        }
    }
    if yaml.free_thresh > yaml.occupied_thresh {
        return Err(ImportError::BadValue {
            line: thresh_lines.1.max(thresh_lines.0),
            key: "free_thresh".into(),
            message: format!(
                "free_thresh {} is above occupied_thresh {}",
                yaml.free_thresh, yaml.occupied_thresh
            ),
        });
    }
    yaml.image = image.ok_or(ImportError::MissingKey { key: "image" })?;
    yaml.resolution = resolution.ok_or(ImportError::MissingKey { key: "resolution" })?;
    yaml.origin = origin.ok_or(ImportError::MissingKey { key: "origin" })?;
    Ok(yaml)
}

/// Drops a `#` comment (at the start or after whitespace, outside quotes).
fn strip_comment(l: &str) -> &str {
    let mut quote = None;
    let mut prev_space = true;
    for (i, c) in l.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == '"' || c == '\'' => quote = Some(c),
            None if c == '#' && prev_space => return &l[..i],
            None => {}
        }
        prev_space = c.is_whitespace();
    }
    l
}

fn unquote(v: &str) -> &str {
    for q in ['"', '\''] {
        if let Some(inner) = v.strip_prefix(q).and_then(|s| s.strip_suffix(q)) {
            return inner;
        }
    }
    v
}

fn number(v: &str) -> Result<f64, String> {
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("expected a number, got {v:?}")),
    }
}

/// `[x, y, yaw]`, finite, yaw zero.
fn pose(v: &str) -> Result<[f64; 3], String> {
    let inner = v
        .strip_prefix('[')
        .and_then(|s| s.strip_suffix(']'))
        .ok_or_else(|| format!("expected a list [x, y, yaw], got {v:?}"))?;
    let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected three numbers [x, y, yaw], got {}",
            parts.len()
        ));
    }
    let mut p = [0.0; 3];
    for (k, s) in parts.iter().enumerate() {
        p[k] = number(s)?;
    }
    if p[0].abs() > MAX_COORDINATE || p[1].abs() > MAX_COORDINATE {
        return Err(format!("the origin lies beyond ±{MAX_COORDINATE} m"));
    }
    if p[2].abs() > 1e-9 {
        return Err(format!(
            "a rotated map (yaw {}) is not supported: culdesac grids are axis-aligned",
            p[2]
        ));
    }
    Ok(p)
}

/// A greyscale image.
#[derive(Debug, Clone, PartialEq)]
pub struct Pgm {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The largest value (white).
    pub maxval: u16,
    /// Values, row-major, top row first.
    pub pixels: Vec<u16>,
}

/// A reader over PGM bytes that skips whitespace and `#` comments.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn skip_blank(&mut self) {
        while let Some(&b) = self.bytes.get(self.at) {
            if b == b'#' {
                while self.bytes.get(self.at).is_some_and(|&b| b != b'\n') {
                    self.at += 1;
                }
            } else if b.is_ascii_whitespace() {
                self.at += 1;
            } else {
                break;
            }
        }
    }

    /// The next decimal number, or an error naming `what`.
    fn number(&mut self, what: &str) -> Result<u64, ImportError> {
        self.skip_blank();
        let start = self.at;
        let mut n: u64 = 0;
        while let Some(&b) = self.bytes.get(self.at).filter(|b| b.is_ascii_digit()) {
            n = n.saturating_mul(10).saturating_add(u64::from(b - b'0'));
            self.at += 1;
        }
        let ends_well = self
            .bytes
            .get(self.at)
            .is_none_or(|b| b.is_ascii_whitespace() || *b == b'#');
        if self.at == start || !ends_well {
            let message = match self.bytes.get(self.at) {
                None => format!("the file ends where {what} should be"),
                Some(&b) => format!("expected {what} (a decimal number), found {:?}", b as char),
            };
            return Err(ImportError::Pgm {
                offset: self.at,
                message,
            });
        }
        Ok(n)
    }

    fn line(&self) -> usize {
        1 + self.bytes[..self.at]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
    }
}

/// Parses a PGM image: `P5` (binary, 1 or 2 bytes per pixel, big-endian) or
/// `P2` (ASCII), header comments allowed.
pub fn parse_pgm(bytes: &[u8]) -> Result<Pgm, ImportError> {
    let binary = match bytes.get(..2) {
        Some(b"P5") => true,
        Some(b"P2") => false,
        _ => {
            let head = &bytes[..bytes.len().min(8)];
            return Err(ImportError::BadMagic {
                found: head.escape_ascii().to_string(),
            });
        }
    };
    let mut c = Cursor { bytes, at: 2 };
    if !c.bytes.get(2).is_some_and(|b| b.is_ascii_whitespace()) {
        return Err(ImportError::BadMagic {
            found: bytes[..bytes.len().min(8)].escape_ascii().to_string(),
        });
    }
    let width = c.number("the width")?;
    let height = c.number("the height")?;
    let (width, height) = checked_size(c.line(), width, height)?;
    let maxval = c.number("the maxval")?;
    let maxval = u16::try_from(maxval)
        .ok()
        .filter(|&m| m > 0)
        .ok_or(ImportError::BadMaxval { found: maxval })?;
    let expected = width * height;
    let mut pixels = Vec::with_capacity(expected);
    if binary {
        // Exactly one whitespace byte separates the maxval from the raster.
        if !bytes.get(c.at).is_some_and(|b| b.is_ascii_whitespace()) {
            return Err(ImportError::Pgm {
                offset: c.at,
                message: "expected one whitespace byte between the maxval and the raster".into(),
            });
        }
        c.at += 1;
        let per = if maxval < 256 { 1 } else { 2 };
        let raster = bytes.get(c.at..).unwrap_or_default();
        if raster.len() < expected * per {
            return Err(ImportError::TruncatedRaster {
                found: raster.len() / per,
                expected,
            });
        }
        for k in 0..expected {
            let v = if per == 1 {
                u16::from(raster[k])
            } else {
                u16::from_be_bytes([raster[2 * k], raster[2 * k + 1]])
            };
            pixels.push(v);
        }
    } else {
        for k in 0..expected {
            c.skip_blank();
            if c.at >= bytes.len() {
                return Err(ImportError::TruncatedRaster { found: k, expected });
            }
            let v = c.number("a pixel value")?;
            match u16::try_from(v) {
                Ok(v) if v <= maxval => pixels.push(v),
                _ => return Err(above(k, width, v, maxval)),
            }
        }
    }
    if let Some(k) = pixels.iter().position(|&v| v > maxval) {
        return Err(above(k, width, u64::from(pixels[k]), maxval));
    }
    Ok(Pgm {
        width,
        height,
        maxval,
        pixels,
    })
}

fn above(k: usize, width: usize, value: u64, maxval: u16) -> ImportError {
    ImportError::PixelAboveMaxval {
        row: k / width,
        column: k % width,
        value,
        maxval: u64::from(maxval),
    }
}

/// The occupancy grid of a map_server image: occupancy `(maxval − v)/maxval`
/// (`v/maxval` when negated); above `occupied_thresh` occupied, below
/// `free_thresh` free, in between unknown, which is occupied.
pub fn ros_grid(yaml: &RosMapYaml, pgm: &Pgm) -> GridSpec {
    ros_grid_as(yaml, pgm, '#')
}

/// [`ros_grid`] for a known map (a scenario's `known_world`): unknown pixels
/// stay `?` (free for a planner).
pub fn ros_grid_known(yaml: &RosMapYaml, pgm: &Pgm) -> GridSpec {
    ros_grid_as(yaml, pgm, '?')
}

fn ros_grid_as(yaml: &RosMapYaml, pgm: &Pgm, unknown: char) -> GridSpec {
    let max = f64::from(pgm.maxval);
    let rows = pgm
        .pixels
        .chunks(pgm.width.max(1))
        .map(|row| {
            row.iter()
                .map(|&v| {
                    let v = f64::from(v);
                    let occ = if yaml.negate {
                        v / max
                    } else {
                        (max - v) / max
                    };
                    // map_server: > occupied_thresh occupied, < free_thresh
                    // free (free_thresh ≤ occupied_thresh), else unknown.
                    if occ < yaml.free_thresh {
                        '.'
                    } else if occ > yaml.occupied_thresh {
                        '#'
                    } else {
                        unknown
                    }
                })
                .collect()
        })
        .collect();
    GridSpec {
        cell: yaml.resolution,
        origin: [yaml.origin[0], yaml.origin[1]],
        rows,
    }
}

/// Parses a map_server YAML and the PGM it names (already read by the caller)
/// into a grid at the YAML's origin.
pub fn parse_ros(yaml: &str, pgm: &[u8]) -> Result<GridSpec, ImportError> {
    let yaml = parse_ros_yaml(yaml)?;
    Ok(ros_grid(&yaml, &parse_pgm(pgm)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "image: m.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

    #[test]
    fn an_ascii_pgm_with_comments_maps_black_to_occupied_and_grey_to_unknown() {
        let pgm = b"P2\n# a comment\n3 2\n# another\n255\n0 205 254\n255 100 250\n";
        let g = parse_ros(YAML, pgm).unwrap();
        assert_eq!(g.rows, vec!["##.", ".#."]);
        assert_eq!(g.origin, [-1.0, 2.0]);
        assert_eq!(g.cell, 0.5);
    }

    #[test]
    fn negate_inverts_the_occupancy() {
        let yaml = YAML.replace("negate: 0", "negate: 1");
        let g = parse_ros(&yaml, b"P5 2 1 255\n\x00\xff").unwrap();
        assert_eq!(g.rows, vec![".#"]);
    }

    #[test]
    fn sixteen_bit_binary_pixels_are_big_endian() {
        let p = parse_pgm(b"P5 2 1 65535\n\x01\x02\xff\xff").unwrap();
        assert_eq!(p.pixels, vec![0x0102, 0xffff]);
    }

    #[test]
    fn comments_and_quotes_in_the_yaml_are_understood() {
        let y = parse_ros_yaml(
            "# map\nimage: \"a b.pgm\" # the image\nresolution: 0.1\norigin: [0, 0, 0]\n",
        )
        .unwrap();
        assert_eq!(y.image, "a b.pgm");
        assert!(!y.negate);
    }
}
