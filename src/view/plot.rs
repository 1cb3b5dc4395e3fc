//! Training curves as one PNG: a grid of line charts (value against iteration, seconds or
//! steps), each with its title, its value range and, when it compares several runs, a legend,
//! drawn with the built-in font.
//!
//! Hand-written on purpose: `plotters` draws text only through a TrueType font from the system
//! or a file, which a headless cluster node may not have; these charts need none.

use crate::view::font::{draw_text, text_width};
use crate::view::png::Image;

/// One chart: a title and one or more lines.
#[derive(Clone, Debug)]
pub struct Series {
    /// Title shown above the chart.
    pub title: String,
    /// The lines, drawn in [`PALETTE`] order; non-finite y are skipped.
    pub lines: Vec<Line>,
}

/// One line of a chart: a legend label (empty: no legend entry) and its (x, y) points.
#[derive(Clone, Debug)]
pub struct Line {
    /// Legend label.
    pub label: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A chart with a single unlabelled line.
    pub fn single(title: &str, points: Vec<(f64, f64)>) -> Self {
        Self {
            title: title.to_string(),
            lines: vec![Line {
                label: String::new(),
                points,
            }],
        }
    }
}

/// Colours of the lines of a chart, in order (repeating after the last).
pub const PALETTE: [[u8; 3]; 6] = [
    [30, 90, 200],
    [220, 90, 20],
    [30, 150, 60],
    [170, 40, 160],
    [120, 120, 120],
    [200, 170, 0],
];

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
    let lines: Vec<Vec<(f64, f64)>> = series
        .lines
        .iter()
        .map(|l| {
            l.points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect()
        })
        .collect();
    let (left, right, top, bottom) = (70.0, w as f64 - 10.0, 26.0, h as f64 - 22.0);
    line(&mut img, (left, top), (left, bottom), AXIS);
    line(&mut img, (left, bottom), (right, bottom), AXIS);
    if lines.iter().all(Vec::is_empty) {
        draw_text(&mut img, 80, h as i64 / 2, "no data", scale, AXIS);
        return img;
    }
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in lines.iter().flatten() {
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
    for (k, pts) in lines.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        for pair in pts.windows(2) {
            line(
                &mut img,
                (sx(pair[0].0), sy(pair[0].1)),
                (sx(pair[1].0), sy(pair[1].1)),
                color,
            );
        }
        if pts.len() == 1 {
            line(
                &mut img,
                (sx(pts[0].0) - 2.0, sy(pts[0].1)),
                (sx(pts[0].0) + 2.0, sy(pts[0].1)),
                color,
            );
        }
    }
    // Legend, top right, one entry per labelled line in its colour.
    let mut y = top as i64 + 2;
    for (k, l) in series.lines.iter().enumerate() {
        if l.label.is_empty() {
            continue;
        }
        let x = right as i64 - text_width(&l.label, 1) as i64 - 2;
        draw_text(&mut img, x, y, &l.label, 1, PALETTE[k % PALETTE.len()]);
        y += 9;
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
        let s = Series::single(
            "reward",
            (0..50).map(|i| (i as f64, i as f64 * 0.1)).collect(),
        );
        let img = chart(&s, 300, 200);
        let blue = |x: usize, y: usize| {
            (y.saturating_sub(3)..(y + 4).min(200)).any(|yy| img.get(x, yy) == PALETTE[0])
        };
        assert!(blue(72, 178), "start near the lower left");
        assert!(blue(288, 26), "end near the upper right");
        assert!(!blue(280, 170), "nothing in the lower right");
    }

    #[test]
    fn two_runs_share_one_chart_in_two_colours() {
        let s = Series {
            title: "success".into(),
            lines: vec![
                Line {
                    label: "a".into(),
                    points: vec![(0.0, 0.0), (10.0, 1.0)],
                },
                Line {
                    label: "b".into(),
                    points: vec![(0.0, 1.0), (10.0, 0.0)],
                },
            ],
        };
        let img = chart(&s, 300, 200);
        let near = |x: usize, y: usize, c: [u8; 3]| {
            (y.saturating_sub(3)..(y + 4).min(200)).any(|yy| img.get(x, yy) == c)
        };
        // Run a rises, run b falls: at the left a is at the bottom, b at the top.
        assert!(near(72, 178, PALETTE[0]) && near(72, 26, PALETTE[1]));
        assert!(!near(72, 178, PALETTE[1]));
    }
}
