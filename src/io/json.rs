//! JSON helpers shared by run directories and evaluation reports: atomic writes (a reader or a
//! re-run shard never sees half a file), a content fingerprint, and NaN through JSON (written
//! as `null`, read back as NaN).

use serde::{Deserialize, Deserializer};
use std::path::Path;

/// Writes `bytes` to `path` atomically: into `<path>.tmp` beside it, then renamed into place.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)
        .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .map_err(|e| anyhow::anyhow!("{}: cannot rename into place: {e}", path.display()))
}

/// 64-bit FNV-1a of `bytes`, as 16 hex digits: a cheap fingerprint that tells whether two
/// files or parameter sets are the same (not a cryptographic hash).
pub fn fnv1a64(bytes: &[u8]) -> String {
    let h = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("{h:016x}")
}

/// Deserialises a number that serde_json wrote as `null` because it was NaN (a metric that was
/// not measured) back into NaN.
pub fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn atomic_writes_leave_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.json");
        write_atomic(&p, b"{}").unwrap();
        write_atomic(&p, b"[1]").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"[1]");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
