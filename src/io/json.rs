//! JSON helpers shared by run directories and evaluation reports: reading and atomic writing,
//! a content fingerprint, NaN through JSON (written as `null`, read back as NaN), and the key at
//! which two documents differ.

use serde::{de::DeserializeOwned, Deserialize, Deserializer, Serialize};
use std::path::Path;

/// Writes `value` as JSON to `path` atomically.
pub fn write_json_atomic<T: Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    crate::io::write_atomic(path, serde_json::to_string(value)?.as_bytes())
}

/// Reads JSON from `path`; errors name the file.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = crate::io::input::read_input_text(path, crate::io::input::MAX_TEXT_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: invalid: {e}", path.display()))
}

/// 64-bit FNV-1a of `bytes`, as 16 hex digits: a cheap fingerprint that tells whether two
/// files or parameter sets are the same (not a cryptographic hash).
pub fn fnv1a64(bytes: &[u8]) -> String {
    let h = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("{h:016x}")
}

/// [`fnv1a64`] of a file's bytes (a label file's identity in reports and run directories);
/// the error names the file.
pub fn file_fingerprint(path: &std::path::Path) -> anyhow::Result<String> {
    let bytes = crate::io::input::read_input(path, crate::io::input::MAX_ARCHIVE_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
    Ok(fnv1a64(&bytes))
}

/// Deserialises a number that serde_json wrote as `null` because it was NaN (a metric that was
/// not measured) back into NaN.
pub fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Where two JSON documents first differ, as a dotted key path (`ppo.learning_rate`): the first
/// key (in key order, `a`'s keys before those only `b` has) whose values differ, followed down
/// while both sides are objects. `None` when they are equal; `Some("")` when they differ but are not both objects.
pub fn differing_key(a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    if a == b {
        return None;
    }
    let (Some(x), Some(y)) = (a.as_object(), b.as_object()) else {
        return Some(String::new());
    };
    let key = x.keys().chain(y.keys()).find(|k| x.get(*k) != y.get(*k))?;
    let null = serde_json::Value::Null;
    let below = differing_key(x.get(key).unwrap_or(&null), y.get(key).unwrap_or(&null));
    Some(match below.as_deref() {
        None | Some("") => key.clone(),
        Some(path) => format!("{key}.{path}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differing_key_names_the_path_to_the_first_difference() {
        let a = serde_json::json!({"seed": 1, "ppo": {"epochs": 4, "lr": 5e-4}, "x": [1]});
        assert_eq!(differing_key(&a, &a), None);
        let mut b = a.clone();
        b["ppo"]["lr"] = serde_json::json!(1e-4);
        assert_eq!(differing_key(&a, &b).as_deref(), Some("ppo.lr"));
        // Keys are compared in order: `ppo` comes before `seed`.
        b["seed"] = serde_json::json!(2);
        assert_eq!(differing_key(&a, &b).as_deref(), Some("ppo.lr"));
        b["ppo"] = a["ppo"].clone();
        assert_eq!(differing_key(&a, &b).as_deref(), Some("seed"));
        let mut c = a.clone();
        c["x"] = serde_json::json!([2]);
        assert_eq!(differing_key(&a, &c).as_deref(), Some("x"));
        // A key only one side has.
        let mut d = a.clone();
        d["extra"] = serde_json::json!(true);
        assert_eq!(differing_key(&a, &d).as_deref(), Some("extra"));
        assert_eq!(
            differing_key(&serde_json::json!(1), &serde_json::json!(2)).as_deref(),
            Some("")
        );
    }

    #[test]
    fn fnv1a64_matches_the_published_test_vectors() {
        assert_eq!(fnv1a64(b""), "cbf29ce484222325");
        assert_eq!(fnv1a64(b"a"), "af63dc4c8601ec8c");
        assert_eq!(fnv1a64(b"foobar"), "85944171f73967e8");
    }

    #[test]
    fn nan_survives_json_as_null() {
        #[derive(serde::Serialize, Deserialize)]
        struct S {
            #[serde(deserialize_with = "f64_or_nan")]
            x: f64,
        }
        let text = serde_json::to_string(&S { x: f64::NAN }).unwrap();
        assert_eq!(text, r#"{"x":null}"#);
        let back: S = serde_json::from_str(&text).unwrap();
        assert!(back.x.is_nan());
        let one: S = serde_json::from_str(r#"{"x":0.1}"#).unwrap();
        assert_eq!(one.x, 0.1);
    }
}
