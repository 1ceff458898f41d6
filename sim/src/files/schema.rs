//! Reading input files safely, and versioned JSON: every file reader (robot, gait, library index,
//! state offset, batch shards) goes through [`read_text`] and [`parse_json`].
//!
//! Invariants of what is accepted:
//! - **Regular files only.** A FIFO, a character or block device (`/dev/zero`, `/dev/urandom`), a
//!   socket or a directory is refused before it is opened for reading: opening a FIFO with no
//!   writer blocks forever and a device never ends. The type is checked on the symlink-resolved
//!   metadata, and again on the opened handle (a file swapped in between is refused as well).
//! - **At most [`MAX_INPUT_BYTES`] (128 MiB).** The largest file gaitlab writes is the trace of
//!   the longest walk it runs (1000 steps, about 72 MB for planar7: 7.15 MB per 100 steps,
//!   measured); reading stops at the limit + 1 byte, so a read's memory is bounded by the limit
//!   whatever the file claims its size is.
//! - **No duplicate JSON keys.** serde_json keeps the last of two equal keys; a file saying
//!   `"gravity"` twice is ambiguous, so it is refused naming the key and its JSON path.
//! - **The schema tag is checked before anything else**, then the content is deserialized with
//!   the JSON path of any bad field in the error.
//!
//! Errors do not repeat the file's path: the caller, which knows the path's role (`--init`,
//! `--robot`, a member of an index), names it once.

use std::cell::RefCell;
use std::fmt;
use std::io::Read;
use std::path::Path;

use serde::de::{DeserializeOwned, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};

use crate::error::{Result, SimError};

/// Largest input file read (bytes): 128 MiB.
pub const MAX_INPUT_BYTES: u64 = 128 << 20;

/// Parses `text` as a `what` file of schema `schema` (the `"schema"` field).
pub fn parse_versioned<T: DeserializeOwned>(text: &str, schema: &str, what: &str) -> Result<T> {
    let value = parse_json(text, what)?;
    match value.get("schema") {
        Some(Value::String(s)) if s == schema => {}
        Some(other) => {
            return Err(SimError::InvalidField {
                field: "schema".into(),
                value: other.to_string(),
                expected: format!("\"{schema}\""),
            })
        }
        None => {
            return Err(SimError::Parse {
                what: what.into(),
                path: ".".into(),
                message: "missing field `schema`".into(),
            })
        }
    }
    deserialize_value(value, what)
}

/// Deserializes a parsed JSON value into `T`, naming the JSON path of a bad field.
pub fn deserialize_value<T: DeserializeOwned>(value: Value, what: &str) -> Result<T> {
    serde_path_to_error::deserialize(value).map_err(|e| SimError::Parse {
        what: what.into(),
        path: e.path().to_string(),
        message: e.inner().to_string(),
    })
}

/// Parses JSON text of a `what` file into a value, refusing a key that appears twice in one
/// object (named with its JSON path, e.g. `torso.mass`).
pub fn parse_json(text: &str, what: &str) -> Result<Value> {
    let duplicate = RefCell::new(None);
    let mut de = serde_json::Deserializer::from_str(text);
    let parsed = StrictValue {
        path: String::new(),
        duplicate: &duplicate,
    }
    .deserialize(&mut de)
    .and_then(|v| de.end().map(|()| v));
    parsed.map_err(|e| match duplicate.into_inner() {
        Some(path) => SimError::DuplicateKey {
            what: what.into(),
            path,
        },
        None => SimError::Parse {
            what: what.into(),
            path: ".".into(),
            message: e.to_string(),
        },
    })
}

/// The object at the top of a `what` file, whose keys must all be in `allowed`.
pub fn expect_object<'v>(
    value: &'v Value,
    allowed: &[&str],
    what: &str,
) -> Result<&'v Map<String, Value>> {
    let parse = |message: String| SimError::Parse {
        what: what.into(),
        path: ".".into(),
        message,
    };
    let map = value
        .as_object()
        .ok_or_else(|| parse(format!("expected a JSON object with keys {allowed:?}")))?;
    match map.keys().find(|k| !allowed.contains(&k.as_str())) {
        Some(k) => Err(parse(format!(
            "unknown field `{k}`, expected one of {allowed:?}"
        ))),
        None => Ok(map),
    }
}

/// Reads a file's text under the rules of the module doc. The error does not name the path.
pub fn read_text(path: &Path) -> Result<String> {
    let io = |source| SimError::Io {
        path: path.display().to_string(),
        source,
    };
    check_regular(&std::fs::metadata(path).map_err(io)?)?;
    let file = std::fs::File::open(path).map_err(io)?;
    check_regular(&file.metadata().map_err(io)?)?;
    let mut bytes = Vec::new();
    file.take(MAX_INPUT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(SimError::FileTooLarge {
            limit: MAX_INPUT_BYTES,
        });
    }
    String::from_utf8(bytes).map_err(|_| {
        io(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "not UTF-8 text",
        ))
    })
}

/// Refuses anything but a regular file of at most [`MAX_INPUT_BYTES`].
fn check_regular(meta: &std::fs::Metadata) -> Result<()> {
    let kind = file_kind(meta);
    if kind != "regular file" {
        return Err(SimError::NotRegularFile { kind });
    }
    if meta.len() > MAX_INPUT_BYTES {
        return Err(SimError::FileTooLarge {
            limit: MAX_INPUT_BYTES,
        });
    }
    Ok(())
}

/// What kind of file `meta` describes, in words.
pub fn file_kind(meta: &std::fs::Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_file() {
        return "regular file";
    }
    if t.is_dir() {
        return "directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "FIFO";
        }
        if t.is_char_device() {
            return "character device";
        }
        if t.is_block_device() {
            return "block device";
        }
        if t.is_socket() {
            return "socket";
        }
    }
    "special file"
}

/// A JSON value whose objects have distinct keys; `path` is where it sits (`torso.mass`,
/// `members[3]`), and the path of the first duplicate key found is stored in `duplicate`.
struct StrictValue<'a> {
    path: String,
    duplicate: &'a RefCell<Option<String>>,
}

impl<'a> StrictValue<'a> {
    fn child(&self, path: String) -> StrictValue<'a> {
        StrictValue {
            path,
            duplicate: self.duplicate,
        }
    }
}

impl<'de> DeserializeSeed<'de> for StrictValue<'_> {
    type Value = Value;
    fn deserialize<D: serde::Deserializer<'de>>(
        self,
        d: D,
    ) -> std::result::Result<Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for StrictValue<'_> {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> std::result::Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> std::result::Result<Value, E> {
        Ok(v.into())
    }
    fn visit_u64<E>(self, v: u64) -> std::result::Result<Value, E> {
        Ok(v.into())
    }
    fn visit_f64<E>(self, v: f64) -> std::result::Result<Value, E> {
        // serde_json refuses an overflowing literal (1e999) itself, so `v` is finite here.
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> std::result::Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }
    fn visit_string<E>(self, v: String) -> std::result::Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> std::result::Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> std::result::Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_some<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<Value, D::Error> {
        self.deserialize(d)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Value, A::Error> {
        let mut out = Vec::new();
        while let Some(v) =
            seq.next_element_seed(self.child(format!("{}[{}]", self.path, out.len())))?
        {
            out.push(v);
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> std::result::Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            let path = if self.path.is_empty() {
                key.clone()
            } else {
                format!("{}.{key}", self.path)
            };
            if out.contains_key(&key) {
                self.duplicate.replace(Some(path.clone()));
                return Err(serde::de::Error::custom(format!("duplicate key `{path}`")));
            }
            let v = map.next_value_seed(self.child(path))?;
            out.insert(key, v);
        }
        Ok(Value::Object(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicate_keys_are_refused_with_their_path() {
        let e = parse_json(r#"{"a": 1, "b": {"c": [1, {"d": 2, "d": 3}]}}"#, "test").unwrap_err();
        match e {
            SimError::DuplicateKey { path, .. } => assert_eq!(path, "b.c[1].d"),
            other => panic!("unexpected {other}"),
        }
        let e = parse_json(r#"{"gravity": 9.81, "gravity": 1.0}"#, "robot file").unwrap_err();
        assert!(e.to_string().contains("`gravity`"), "{e}");
    }

    #[test]
    fn distinct_keys_parse_as_serde_json_does() {
        let text = r#"{"a": [1, -2, 3.5, true, null, "x"], "b": {"a": {}}}"#;
        let loose: Value = serde_json::from_str(text).unwrap();
        assert_eq!(parse_json(text, "t").unwrap(), loose);
        assert!(
            parse_json(r#"{"c": 1e999}"#, "t").is_err(),
            "overflowing literal"
        );
        assert!(parse_json("{\"a\": 1} x", "t").is_err(), "trailing text");
        assert!(parse_json("{\"a\": ", "t").is_err(), "truncated");
    }

    #[cfg(unix)]
    #[test]
    fn special_files_are_refused_without_blocking() {
        for path in ["/dev/zero", "/dev/null", "/"] {
            let e = read_text(Path::new(path)).unwrap_err();
            assert!(matches!(e, SimError::NotRegularFile { .. }), "{path}: {e}");
        }
    }

    #[test]
    fn a_file_over_the_limit_is_refused() {
        let dir = std::env::temp_dir().join(format!("gaitlab-schema-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("big.json");
        let f = std::fs::File::create(&path).unwrap();
        f.set_len(MAX_INPUT_BYTES + 1).unwrap(); // sparse: no disk used
        let e = read_text(&path).unwrap_err();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(matches!(e, SimError::FileTooLarge { .. }), "{e}");
    }
}
