//! An RGB image in memory (what the renderer and the plots draw into) and its PNG encoding by
//! the `png` crate.

use std::path::Path;

/// An RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width (pixels).
    pub width: usize,
    /// Height (pixels).
    pub height: usize,
    /// Pixels, 3 bytes each, row-major.
    pub rgb: Vec<u8>,
}

impl Image {
    /// A `width` × `height` image filled with `color`.
    pub fn new(width: usize, height: usize, color: [u8; 3]) -> Self {
        Self {
            width,
            height,
            rgb: color.repeat(width * height),
        }
    }

    /// Sets pixel (x, y) if it lies inside.
    pub fn set(&mut self, x: i64, y: i64, color: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = 3 * (y as usize * self.width + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&color);
        }
    }

    /// Pixel (x, y).
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Copies `other` with its top-left corner at (x, y).
    pub fn blit(&mut self, other: &Image, x: usize, y: usize) {
        for row in 0..other.height {
            for col in 0..other.width {
                self.set((x + col) as i64, (y + row) as i64, other.get(col, row));
            }
        }
    }

    /// The PNG file bytes (8-bit RGB, the `png` crate's encoder).
    pub fn encode_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        // An in-memory image whose buffer matches its size: the encoder cannot fail on it.
        let mut writer = encoder.write_header().expect("in-memory PNG header");
        writer
            .write_image_data(&self.rgb)
            .expect("in-memory PNG data of the image's own size");
        writer.finish().expect("in-memory PNG end");
        out
    }

    /// Writes the image as PNG, atomically; the error names the file.
    pub fn write_png(&self, path: &Path) -> anyhow::Result<()> {
        crate::io::write_atomic(path, &self.encode_png())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_decodes_to_the_pixels() {
        let mut img = Image::new(3, 2, [10, 20, 30]);
        img.set(1, 1, [255, 0, 0]);
        let png = img.encode_png();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let mut reader = png::Decoder::new(std::io::Cursor::new(png))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (3, 2));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(&buf[..info.buffer_size()], &img.rgb[..]);
    }
}
