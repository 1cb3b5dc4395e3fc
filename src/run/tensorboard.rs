//! A minimal TensorBoard scalar writer: `events.out.tfevents.*` files of `Event` protobufs in
//! TFRecord framing (length, masked CRC-32C, data, masked CRC-32C), encoded by hand.

use std::io::Write;
use std::path::Path;

/// Appends scalar events to one event file.
pub struct EventWriter {
    file: std::fs::File,
}

fn crc32c(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c(data);
    (c.rotate_right(15)).wrapping_add(0xa282_ead8)
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn event(wall_time: f64, step: i64, body: &[u8]) -> Vec<u8> {
    let mut e = vec![0x09];
    e.extend(wall_time.to_le_bytes());
    e.push(0x10);
    varint(step as u64, &mut e);
    e.extend_from_slice(body);
    e
}

impl EventWriter {
    /// Creates `dir` and a new event file in it (one per session: a resumed run adds a file).
    pub fn open(dir: &Path, first_step: usize) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let path = dir.join(format!("events.out.tfevents.{secs}.dgrasp.{first_step}"));
        let mut w = Self {
            file: std::fs::File::create(&path)
                .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", path.display()))?,
        };
        let mut body = vec![0x1a];
        let version = b"brain.Event:2";
        varint(version.len() as u64, &mut body);
        body.extend_from_slice(version);
        w.record(&event(now(), 0, &body))?;
        Ok(w)
    }

    fn record(&mut self, data: &[u8]) -> anyhow::Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        self.file.write_all(&len)?;
        self.file.write_all(&masked_crc(&len).to_le_bytes())?;
        self.file.write_all(data)?;
        self.file.write_all(&masked_crc(data).to_le_bytes())?;
        Ok(())
    }

    /// Writes one event holding every scalar at `step`.
    pub fn scalars(&mut self, step: usize, values: &[(String, f64)]) -> anyhow::Result<()> {
        let mut summary = Vec::new();
        for (tag, v) in values {
            let mut value = vec![0x0a];
            varint(tag.len() as u64, &mut value);
            value.extend_from_slice(tag.as_bytes());
            value.push(0x15);
            value.extend((*v as f32).to_le_bytes());
            summary.push(0x0a);
            varint(value.len() as u64, &mut summary);
            summary.extend(value);
        }
        let mut body = vec![0x2a];
        varint(summary.len() as u64, &mut body);
        body.extend(summary);
        self.record(&event(now(), step as i64, &body))?;
        self.file.flush()?;
        Ok(())
    }
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        // CRC-32C of "123456789" is 0xE3069283.
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
    }
}
