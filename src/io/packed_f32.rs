//! f32 vectors packed into JSON: the little-endian bytes of the values as one base64 string
//! (RFC 4648, standard alphabet, padded). Exact, and 5.33 characters a value where JSON numbers
//! take about 12: a 111,463-parameter policy is 0.59 MB instead of 1.31 MB.
//!
//! The base64 is the `base64` crate's; this file is the serde glue.
//!
//! Use as `#[serde(with = "crate::io::packed_f32")]` on a `Vec<f32>` field. Reading accepts the
//! packed string or a plain array of numbers (every file written before packing existed).

use base64::Engine;
use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserializer, Serializer};
use std::fmt;

/// Serialises `values` as the base64 string of their little-endian bytes.
pub fn serialize<S: Serializer>(values: &[f32], serializer: S) -> Result<S::Ok, S::Error> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    serializer.serialize_str(&encode(&bytes))
}

/// Reads a packed string or an array of numbers.
pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<f32>, D::Error> {
    deserializer.deserialize_any(PackedOrNumbers)
}

struct PackedOrNumbers;

impl<'de> Visitor<'de> for PackedOrNumbers {
    type Value = Vec<f32>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an array of numbers or a base64 string of little-endian f32 values")
    }

    fn visit_str<E: de::Error>(self, text: &str) -> Result<Vec<f32>, E> {
        let bytes = decode(text).map_err(E::custom)?;
        if !bytes.len().is_multiple_of(4) {
            return Err(E::custom(format!(
                "packed f32 values: {} bytes is not a whole number of 4-byte values",
                bytes.len()
            )));
        }
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<f32>, A::Error> {
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0));
        while let Some(v) = seq.next_element::<f32>()? {
            out.push(v);
        }
        Ok(out)
    }
}

/// Base64 (standard alphabet, padded) of `bytes`.
pub fn encode(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// The bytes of a padded base64 string; the error names what is wrong and where.
pub fn decode(text: &str) -> Result<Vec<u8>, String> {
    base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(|e| format!("packed f32 values: not base64 ({e})"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_the_rfc_4648_vectors() {
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(encode(plain.as_bytes()), coded);
            assert_eq!(decode(coded).unwrap(), plain.as_bytes());
        }
    }

    #[test]
    fn bad_base64_is_refused_with_its_position() {
        let err = |t: &str| decode(t).unwrap_err();
        assert!(err("Zm9").contains("not base64"), "{}", err("Zm9"));
        assert!(err("Zm*v").contains("offset 2"), "{}", err("Zm*v"));
        assert!(err("Zg==Zm9v").contains("not base64"));
    }

    #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
    struct Holder {
        #[serde(with = "super")]
        v: Vec<f32>,
    }

    #[test]
    fn values_round_trip_bit_for_bit_and_plain_arrays_still_read() {
        let v = vec![
            0.0,
            -0.0,
            1.0,
            -0.148_867_74,
            f32::MIN_POSITIVE,
            f32::MAX,
            1e-45,
        ];
        let text = serde_json::to_string(&Holder { v: v.clone() }).unwrap();
        assert!(text.starts_with("{\"v\":\""), "{text}");
        let back: Holder = serde_json::from_str(&text).unwrap();
        let bits = |x: &[f32]| x.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.v), bits(&v));
        let plain: Holder = serde_json::from_str("{\"v\":[1.5,-0.25,3]}").unwrap();
        assert_eq!(plain.v, vec![1.5, -0.25, 3.0]);
        let odd = serde_json::from_str::<Holder>("{\"v\":\"AAAA\"}").unwrap_err();
        assert!(odd.to_string().contains("3 bytes"), "{odd}");
    }
}
