//! The few keys of a map_server YAML file, parsed by hand (flat `key: value`
//! lines, `#` comments, single or double quotes, `origin` as a flow list).

use super::MapError;

/// What a map_server YAML file says.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct MapMeta {
    /// The `image:` value as written (relative to the YAML's directory unless absolute).
    pub image: Option<String>,
    /// The line of `image:` (0 without one).
    pub image_line: usize,
    pub resolution: f64,
    pub origin: [f64; 3],
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    /// `mode:` (map_server's default, trinary, when absent).
    pub mode: super::MapMode,
}

/// Cuts a trailing `# comment` (a `#` at the start or after a space, outside quotes).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    let mut previous = ' ';
    for (i, c) in line.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == '"' || c == '\'' => quote = Some(c),
            None if c == '#' && previous.is_whitespace() => return &line[..i],
            None => {}
        }
        previous = c;
    }
    line
}

/// Removes one level of matching quotes; `\"` and `\\` are unescaped in double quotes.
fn unquote(value: &str) -> Result<String, String> {
    let v = value.trim();
    let bytes = v.as_bytes();
    match bytes.first() {
        Some(&q @ (b'"' | b'\'')) => {
            if v.len() < 2 || bytes[v.len() - 1] != q {
                return Err(format!("unterminated quote in {v}"));
            }
            let inner = &v[1..v.len() - 1];
            if q == b'"' {
                Ok(inner.replace("\\\"", "\"").replace("\\\\", "\\"))
            } else {
                Ok(inner.replace("''", "'"))
            }
        }
        _ => Ok(v.to_string()),
    }
}

fn number(key: &str, value: &str) -> Result<f64, String> {
    let v = unquote(value)?;
    v.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .ok_or_else(|| format!("{key}: expected a finite number, found {v:?}"))
}

/// Parses the YAML text. `path` names the file in errors.
pub(super) fn parse(text: &str, path: &str) -> Result<MapMeta, MapError> {
    let mut image = None;
    let mut resolution = None;
    let mut origin = None;
    let mut negate = None;
    let mut occupied = None;
    let mut free = None;
    let mut mode = None;
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        let err = |message: String| MapError::Parse {
            path: path.to_string(),
            line,
            message,
        };
        let content = strip_comment(raw).trim();
        if content.is_empty() || content == "---" || content == "..." {
            continue;
        }
        let (key, value) = content
            .split_once(':')
            .ok_or_else(|| err(format!("expected `key: value`, found {content:?}")))?;
        let key = unquote(key).map_err(&err)?;
        let value = value.trim();
        let duplicate = || err(format!("duplicate key {key}"));
        match key.as_str() {
            "image" => {
                let v = unquote(value).map_err(&err)?;
                if v.is_empty() {
                    return Err(err("image: empty file name".into()));
                }
                if image.replace((v, line)).is_some() {
                    return Err(duplicate());
                }
            }
            "resolution" => {
                let r = number("resolution", value).map_err(&err)?;
                if r <= 0.0 {
                    return Err(err(format!("resolution must be positive, found {r}")));
                }
                if resolution.replace(r).is_some() {
                    return Err(duplicate());
                }
            }
            "origin" => {
                let inner = value
                    .strip_prefix('[')
                    .and_then(|v| v.strip_suffix(']'))
                    .ok_or_else(|| err(format!("origin: expected [x, y, yaw], found {value:?}")))?;
                let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
                if parts.len() != 3 {
                    return Err(err(format!(
                        "origin: expected 3 numbers [x, y, yaw], found {}",
                        parts.len()
                    )));
                }
                let mut o = [0.0; 3];
                for (slot, (part, name)) in o.iter_mut().zip(parts.iter().zip(["x", "y", "yaw"])) {
                    *slot = number(&format!("origin {name}"), part).map_err(&err)?;
                }
                if o[2] != 0.0 {
                    return Err(err(format!(
                        "origin yaw {} is not supported: maps must be axis-aligned (yaw 0)",
                        o[2]
                    )));
                }
                if origin.replace(o).is_some() {
                    return Err(duplicate());
                }
            }
            "negate" => {
                let v = match unquote(value).map_err(&err)?.as_str() {
                    "0" | "false" | "False" | "FALSE" => false,
                    "1" | "true" | "True" | "TRUE" => true,
                    other => return Err(err(format!("negate: expected 0 or 1, found {other:?}"))),
                };
                if negate.replace(v).is_some() {
                    return Err(duplicate());
                }
            }
            "occupied_thresh" | "free_thresh" => {
                let t = number(&key, value).map_err(&err)?;
                if !(0.0..=1.0).contains(&t) {
                    return Err(err(format!("{key} must be in [0, 1], found {t}")));
                }
                let slot = if key == "occupied_thresh" {
                    &mut occupied
                } else {
                    &mut free
                };
                if slot.replace((t, line)).is_some() {
                    return Err(duplicate());
                }
            }
            "mode" => {
                let m = match unquote(value).map_err(&err)?.as_str() {
                    "trinary" => super::MapMode::Trinary,
                    "scale" => super::MapMode::Scale,
                    "raw" => super::MapMode::Raw,
                    other => {
                        return Err(err(format!(
                            "mode: expected trinary, scale or raw, found {other:?}"
                        )));
                    }
                };
                if mode.replace(m).is_some() {
                    return Err(duplicate());
                }
            }
            // map_server ignores keys it does not know; so do we.
            _ => {}
        }
    }
    let missing = |key: &str| MapError::Format {
        path: path.to_string(),
        message: format!("missing key {key}"),
    };
    let (occupied_thresh, occupied_line) = occupied.unwrap_or((super::DEFAULT_OCCUPIED_THRESH, 0));
    let (free_thresh, free_line) = free.unwrap_or((super::DEFAULT_FREE_THRESH, 0));
    if free_thresh > occupied_thresh {
        // At the later of the two keys (the one that made them cross).
        return Err(MapError::Parse {
            path: path.to_string(),
            line: occupied_line.max(free_line),
            message: format!(
                "free_thresh {free_thresh} is above occupied_thresh {occupied_thresh}"
            ),
        });
    }
    Ok(MapMeta {
        image_line: image.as_ref().map_or(0, |(_, l)| *l),
        image: image.map(|(i, _)| i),
        resolution: resolution.ok_or_else(|| missing("resolution"))?,
        origin: origin.ok_or_else(|| missing("origin"))?,
        negate: negate.unwrap_or(false),
        occupied_thresh,
        free_thresh,
        mode: mode.unwrap_or_default(),
    })
}

/// `value` as a YAML scalar: bare when it is a plain file name, else double-quoted.
fn scalar(value: &str) -> String {
    let plain = !value.is_empty()
        && value
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"._-/+".contains(&b));
    if plain {
        value.to_string()
    } else {
        format!("\"{}\"", value.replace('\\', "\\\\").replace('"', "\\\""))
    }
}

/// The YAML text for `meta` (numbers at full precision, so they read back exactly).
pub(super) fn render(meta: &MapMeta) -> String {
    let image = meta.image.as_deref().unwrap_or("");
    let [x, y, _] = meta.origin;
    format!(
        "image: {}\nresolution: {}\norigin: [{x:?}, {y:?}, 0.0]\nnegate: {}\noccupied_thresh: {}\nfree_thresh: {}\n",
        scalar(image),
        meta.resolution,
        u8::from(meta.negate),
        meta.occupied_thresh,
        meta.free_thresh,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_map_server_yaml() {
        let text = "# saved\nimage: \"my map.pgm\"  # the image\nresolution: 0.050000\n\
                    origin: [-10.5, 3, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n\
                    free_thresh: 0.196\nmode: 'trinary'\nunknown_key: whatever\n";
        let m = parse(text, "m.yaml").unwrap();
        assert_eq!(m.image.as_deref(), Some("my map.pgm"));
        assert_eq!(m.resolution, 0.05);
        assert_eq!(m.origin, [-10.5, 3.0, 0.0]);
        assert!(!m.negate);
        assert_eq!((m.occupied_thresh, m.free_thresh), (0.65, 0.196));
        assert_eq!(m.mode, super::super::MapMode::Trinary);
        for (text, mode) in [
            ("mode: scale", super::super::MapMode::Scale),
            ("mode: raw", super::super::MapMode::Raw),
            ("", super::super::MapMode::Trinary),
        ] {
            let y = format!("resolution: 1\norigin: [0, 0, 0]\n{text}\n");
            assert_eq!(parse(&y, "m.yaml").unwrap().mode, mode);
        }
    }

    #[test]
    fn render_then_parse_is_exact() {
        let m = MapMeta {
            image: Some("we \"quote\" #this.pgm".into()),
            image_line: 1,
            resolution: 0.1 + 0.2,
            origin: [-1.0 / 3.0, 12.0, 0.0],
            negate: true,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode: super::super::MapMode::Trinary,
        };
        assert_eq!(parse(&render(&m), "r.yaml").unwrap(), m);
    }

    #[test]
    fn errors_name_the_line() {
        for (text, line, needle) in [
            (
                "image: a.pgm\nresolution: -0.05\norigin: [0, 0, 0]\n",
                2,
                "positive",
            ),
            ("image: a.pgm\nresolution: nan\n", 2, "finite"),
            (
                "image: a.pgm\nresolution: 0.05\norigin: [0, 0]\n",
                3,
                "3 numbers",
            ),
            (
                "image: a.pgm\nresolution: 0.05\norigin: 0 0 0\n",
                3,
                "[x, y, yaw]",
            ),
            (
                "image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0.5]\n",
                3,
                "yaw",
            ),
            ("image: a.pgm\njunk line\n", 2, "key: value"),
            ("image: a.pgm\nmode: rw\n", 2, "trinary, scale or raw"),
            ("image: a.pgm\nmode: raw\nmode: scale\n", 3, "duplicate"),
            ("image: a.pgm\nnegate: maybe\n", 2, "negate"),
            ("image: a.pgm\nimage: b.pgm\n", 2, "duplicate"),
            ("image: \"a.pgm\n", 1, "quote"),
            ("image: a.pgm\nfree_thresh: 1.5\n", 2, "[0, 1]"),
        ] {
            match parse(text, "bad.yaml") {
                Err(e @ MapError::Parse { .. }) => {
                    let s = e.to_string();
                    assert!(s.starts_with(&format!("bad.yaml:{line}: ")), "{s}");
                    assert!(s.contains(needle), "{needle}: {s}");
                }
                other => panic!("{text:?}: {other:?}"),
            }
        }
        let e = parse("image: a.pgm\norigin: [0, 0, 0]\n", "bad.yaml").unwrap_err();
        assert_eq!(e.to_string(), "bad.yaml: missing key resolution");
    }
}
