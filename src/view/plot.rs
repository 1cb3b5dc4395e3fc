//! Training curves of a run as one PNG: a grid of line charts (value against iteration), each
//! with its title and its value range, drawn with the built-in font.

use crate::view::font::{draw_text, text_width};
use crate::view::png::Image;

/// One chart: a title and (x, y) points (non-finite y are skipped).
#[derive(Clone, Debug)]
pub struct Series {
    /// Title shown above the chart.
    pub title: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

const LINE: [u8; 3] = [30, 90, 200];
const AXIS: [u8; 3] = [90, 90, 90];
const TEXT: [u8; 3] = [20, 20, 20];

fn line(img: &mut Image, (x0, y0): (f64, f64), (x1, y1): (f64, f64), color: [u8; 3]) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
        img.set(x.round() as i64, y.round() as i64, color);
        img.set(x.round() as i64, y.round() as i64 + 1, color);
    }
}

/// Formats an axis value compactly.
fn number(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

/// Draws one chart into a `w` × `h` image.
pub fn chart(series: &Series, w: usize, h: usize) -> Image {
    let mut img = Image::new(w, h, [255; 3]);
    let scale = 2;
    draw_text(&mut img, 8, 6, &series.title, scale, TEXT);
    let pts: Vec<(f64, f64)> = series
        .points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let (left, right, top, bottom) = (70.0, w as f64 - 10.0, 26.0, h as f64 - 22.0);
    line(&mut img, (left, top), (left, bottom), AXIS);
    line(&mut img, (left, bottom), (right, bottom), AXIS);
    if pts.is_empty() {
        draw_text(&mut img, 80, h as i64 / 2, "no data", scale, AXIS);
        return img;
    }
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in &pts {
        xmin = xmin.min(x);
        xmax = xmax.max(x);
        ymin = ymin.min(y);
        ymax = ymax.max(y);
    }
    if xmax == xmin {
        xmax = xmin + 1.0;
    }
    if ymax == ymin {
        ymax = ymin + 1.0;
    }
    let sx = |x: f64| left + (x - xmin) / (xmax - xmin) * (right - left);
    let sy = |y: f64| bottom - (y - ymin) / (ymax - ymin) * (bottom - top);
    for pair in pts.windows(2) {
        line(
            &mut img,
            (sx(pair[0].0), sy(pair[0].1)),
            (sx(pair[1].0), sy(pair[1].1)),
            LINE,
        );
    }
    if pts.len() == 1 {
        line(
            &mut img,
            (sx(pts[0].0) - 2.0, sy(pts[0].1)),
            (sx(pts[0].0) + 2.0, sy(pts[0].1)),
            LINE,
        );
    }
    draw_text(&mut img, 4, top as i64, &number(ymax), 1, TEXT);
    draw_text(&mut img, 4, bottom as i64 - 5, &number(ymin), 1, TEXT);
    draw_text(
        &mut img,
        left as i64,
        bottom as i64 + 6,
        &number(xmin),
        1,
        TEXT,
    );
    let xm = number(xmax);
    draw_text(
        &mut img,
        right as i64 - text_width(&xm, 1) as i64,
        bottom as i64 + 6,
        &xm,
        1,
        TEXT,
    );
    img
}

/// All charts tiled `columns` wide, each `w` × `h`.
pub fn chart_grid(series: &[Series], columns: usize, w: usize, h: usize) -> Image {
    let columns = columns.max(1);
    let rows = series.len().div_ceil(columns).max(1);
    let mut img = Image::new(columns * w, rows * h, [255; 3]);
    for (k, s) in series.iter().enumerate() {
        img.blit(&chart(s, w, h), (k % columns) * w, (k / columns) * h);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rising_series_is_drawn_from_lower_left_to_upper_right() {
        let s = Series {
            title: "reward".into(),
            points: (0..50).map(|i| (i as f64, i as f64 * 0.1)).collect(),
        };
        let img = chart(&s, 300, 200);
        let blue = |x: usize, y: usize| {
            (y.saturating_sub(3)..(y + 4).min(200)).any(|yy| img.get(x, yy) == LINE)
        };
        assert!(blue(72, 178), "start near the lower left");
        assert!(blue(288, 26), "end near the upper right");
        assert!(!blue(280, 170), "nothing in the lower right");
    }
}
