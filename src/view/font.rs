//! A 3 × 5 pixel font (digits, lower-case letters, a few signs; upper case drawn as lower case)
//! for labels on plots and contact sheets.
//!
//! Hand-written on purpose: text without any font file or system font (see `plot.rs`).

use crate::view::png::Image;

/// Glyph rows top to bottom, three pixels each ('1' lit).
const GLYPHS: &[(char, &str)] = &[
    ('0', "111101101101111"),
    ('1', "010110010010111"),
    ('2', "111001111100111"),
    ('3', "111001111001111"),
    ('4', "101101111001001"),
    ('5', "111100111001111"),
    ('6', "111100111101111"),
    ('7', "111001001001001"),
    ('8', "111101111101111"),
    ('9', "111101111001111"),
    ('a', "010101111101101"),
    ('b', "110101110101110"),
    ('c', "011100100100011"),
    ('d', "110101101101110"),
    ('e', "111100110100111"),
    ('f', "111100110100100"),
    ('g', "011100101101011"),
    ('h', "101101111101101"),
    ('i', "111010010010111"),
    ('j', "001001001101010"),
    ('k', "101101110101101"),
    ('l', "100100100100111"),
    ('m', "101111111101101"),
    ('n', "110101101101101"),
    ('o', "010101101101010"),
    ('p', "110101110100100"),
    ('q', "010101101110011"),
    ('r', "110101110101101"),
    ('s', "011100010001110"),
    ('t', "111010010010010"),
    ('u', "101101101101111"),
    ('v', "101101101101010"),
    ('w', "101101111111101"),
    ('x', "101101010101101"),
    ('y', "101101010010010"),
    ('z', "111001010100111"),
    ('.', "000000000000010"),
    (',', "000000000010100"),
    ('-', "000000111000000"),
    ('_', "000000000000111"),
    ('+', "000010111010000"),
    ('/', "001001010100100"),
    ('(', "010100100100010"),
    (')', "010001001001010"),
    (':', "000010000010000"),
    ('=', "000111000111000"),
    ('%', "101001010100101"),
];

fn glyph(c: char) -> Option<&'static str> {
    let c = c.to_ascii_lowercase();
    GLYPHS.iter().find(|g| g.0 == c).map(|g| g.1)
}

/// Width in pixels of `text` at `scale` (4 × scale per character).
pub fn text_width(text: &str, scale: usize) -> usize {
    text.chars().count() * 4 * scale
}

/// Draws `text` with its top-left corner at (x, y), each font pixel `scale` × `scale`;
/// characters without a glyph are drawn as blanks.
pub fn draw_text(img: &mut Image, x: i64, y: i64, text: &str, scale: usize, color: [u8; 3]) {
    let s = scale as i64;
    for (k, c) in text.chars().enumerate() {
        let Some(bits) = glyph(c) else { continue };
        let ox = x + k as i64 * 4 * s;
        for (i, b) in bits.bytes().enumerate() {
            if b == b'1' {
                let (row, col) = ((i / 3) as i64, (i % 3) as i64);
                for dy in 0..s {
                    for dx in 0..s {
                        img.set(ox + col * s + dx, y + row * s + dy, color);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glyphs_are_complete_and_text_lights_pixels() {
        assert!(GLYPHS.iter().all(|g| g.1.len() == 15));
        let mut img = Image::new(40, 10, [0; 3]);
        draw_text(&mut img, 0, 0, "Re 1.5", 1, [255; 3]);
        let lit = img.rgb.chunks(3).filter(|p| p[0] == 255).count();
        let expected: usize = "re1.5"
            .chars()
            .map(|c| glyph(c).unwrap().bytes().filter(|&b| b == b'1').count())
            .sum();
        assert_eq!(lit, expected);
        assert_eq!(text_width("abc", 2), 24);
    }
}
