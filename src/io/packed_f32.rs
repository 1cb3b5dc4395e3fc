//! f32 vectors packed into JSON: the little-endian bytes of the values as one base64 string
//! (RFC 4648, standard alphabet, padded). Exact, and 5.33 characters a value where JSON numbers
//! take about 12: a 111,463-parameter policy is 0.59 MB instead of 1.31 MB.
//!
//! Use as `#[serde(with = "crate::io::packed_f32")]` on a `Vec<f32>` field. Reading accepts the
//! packed string or a plain array of numbers (every file written before packing existed).

use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserializer, Serializer};
use std::fmt;

const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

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
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// The bytes of a padded base64 string; the error names the first offending character.
pub fn decode(text: &str) -> Result<Vec<u8>, String> {
    let t = text.as_bytes();
    if !t.len().is_multiple_of(4) {
        return Err(format!(
            "packed f32 values: base64 length {} is not a multiple of 4",
            t.len()
        ));
    }
    let mut out = Vec::with_capacity(t.len() / 4 * 3);
    for (q, quad) in t.chunks(4).enumerate() {
        let last = q + 1 == t.len() / 4;
        let pad = quad.iter().rev().take_while(|&&c| c == b'=').count();
        if pad > 2 || (pad > 0 && !last) {
            return Err(format!(
                "packed f32 values: misplaced '=' in base64 at character {}",
                q * 4 + 4 - pad
            ));
        }
        let mut n = 0u32;
        for (k, &c) in quad[..4 - pad].iter().enumerate() {
            let v = ALPHABET.iter().position(|&a| a == c).ok_or_else(|| {
                format!(
                    "packed f32 values: '{}' at character {} is not base64",
                    c as char,
                    q * 4 + k
                )
            })?;
            n |= (v as u32) << (18 - 6 * k);
        }
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&bytes[..3 - pad]);
    }
    Ok(out)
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
        assert!(decode("Zm9").unwrap_err().contains("multiple of 4"));
        assert!(decode("Zm*v").unwrap_err().contains("'*' at character 2"));
        assert!(decode("Zg==Zm9v").unwrap_err().contains("misplaced '='"));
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
