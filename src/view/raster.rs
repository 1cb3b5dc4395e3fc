//! A small software rasteriser: perspective camera, z-buffered flat-shaded triangles, no GPU.
//!
//! Hand-written on purpose: the crates that rasterise 3D scenes need a GPU or a windowing
//! system, which the headless machines this runs on lack.

use crate::view::png::Image;
use nalgebra::{Isometry3, Matrix4, Point3, Vector3};

/// A pinhole camera looking from `eye` at `target` with world z up.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    /// Camera position (world, m).
    pub eye: Point3<f64>,
    /// Point looked at (world, m).
    pub target: Point3<f64>,
    /// Vertical field of view (rad).
    pub fov_y: f64,
}

impl Camera {
    /// A camera orbiting `target` at `distance` (m), `azimuth` about world z from +x and
    /// `elevation` above the horizontal (rad).
    pub fn orbit(target: Point3<f64>, distance: f64, azimuth: f64, elevation: f64) -> Self {
        let dir = Vector3::new(
            elevation.cos() * azimuth.cos(),
            elevation.cos() * azimuth.sin(),
            elevation.sin(),
        );
        Self {
            eye: target + dir * distance,
            target,
            fov_y: 40f64.to_radians(),
        }
    }

    fn view(&self) -> Isometry3<f64> {
        Isometry3::look_at_rh(&self.eye, &self.target, &Vector3::z())
    }
}

/// A frame being drawn: colour and depth buffers.
pub struct Canvas {
    /// The colour buffer.
    pub image: Image,
    depth: Vec<f64>,
    view_projection: Matrix4<f64>,
    view: Isometry3<f64>,
    light: Vector3<f64>,
}

impl Canvas {
    /// A `width` × `height` canvas cleared to `background`, seen through `camera`.
    pub fn new(width: usize, height: usize, background: [u8; 3], camera: &Camera) -> Self {
        let proj = Matrix4::new_perspective(width as f64 / height as f64, camera.fov_y, 0.01, 20.0);
        let view = camera.view();
        // A light from over the camera's right shoulder.
        let light = (camera.eye - camera.target).normalize() + Vector3::new(0.0, 0.0, 0.8);
        Self {
            image: Image::new(width, height, background),
            depth: vec![f64::INFINITY; width * height],
            view_projection: proj * view.to_homogeneous(),
            view,
            light: light.normalize(),
        }
    }

    /// Pixel coordinates and view depth of a world point; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.view_projection * p.to_homogeneous();
        if c.w <= 1e-6 {
            return None;
        }
        let (w, h) = (self.image.width as f64, self.image.height as f64);
        let x = (c.x / c.w * 0.5 + 0.5) * w;
        let y = (0.5 - c.y / c.w * 0.5) * h;
        let z = -(self.view * p).z;
        Some((x, y, z))
    }

    /// Draws a world triangle, flat shaded: `color` × (ambient + diffuse) by its normal.
    pub fn triangle(&mut self, a: Point3<f64>, b: Point3<f64>, c: Point3<f64>, color: [u8; 3]) {
        let n = (b - a).cross(&(c - a));
        // A degenerate or non-finite triangle covers no pixel (a NaN one would scan the canvas).
        if n.norm() == 0.0 || !n.norm().is_finite() {
            return;
        }
        let shade = 0.35 + 0.65 * n.normalize().dot(&self.light).abs();
        let col = color.map(|v| (v as f64 * shade).min(255.0) as u8);
        let (Some(pa), Some(pb), Some(pc)) = (self.project(&a), self.project(&b), self.project(&c))
        else {
            return;
        };
        let (w, h) = (self.image.width as f64, self.image.height as f64);
        let x0 = pa.0.min(pb.0).min(pc.0).floor().max(0.0);
        let x1 = pa.0.max(pb.0).max(pc.0).ceil().min(w - 1.0);
        let y0 = pa.1.min(pb.1).min(pc.1).floor().max(0.0);
        let y1 = pa.1.max(pb.1).max(pc.1).ceil().min(h - 1.0);
        let area = (pb.0 - pa.0) * (pc.1 - pa.1) - (pc.0 - pa.0) * (pb.1 - pa.1);
        if !area.is_finite() || area.abs() < 1e-12 || x0 > x1 || y0 > y1 {
            return;
        }
        for y in y0 as usize..=y1 as usize {
            for x in x0 as usize..=x1 as usize {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let w0 = ((pb.0 - px) * (pc.1 - py) - (pc.0 - px) * (pb.1 - py)) / area;
                let w1 = ((pc.0 - px) * (pa.1 - py) - (pa.0 - px) * (pc.1 - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * pa.2 + w1 * pb.2 + w2 * pc.2;
                let i = y * self.image.width + x;
                if z < self.depth[i] {
                    self.depth[i] = z;
                    self.image.set(x as i64, y as i64, col);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearer_triangles_cover_farther_ones() {
        let cam = Camera::orbit(Point3::origin(), 1.0, 0.0, 0.0);
        let mut c = Canvas::new(64, 64, [0; 3], &cam);
        // Two squares facing the camera (on +x): the far one red, the near one green.
        let quad = |c: &mut Canvas, x: f64, s: f64, col: [u8; 3]| {
            let p = |y: f64, z: f64| Point3::new(x, y, z);
            c.triangle(p(-s, -s), p(s, -s), p(s, s), col);
            c.triangle(p(-s, -s), p(s, s), p(-s, s), col);
        };
        quad(&mut c, 0.2, 0.05, [0, 255, 0]);
        quad(&mut c, 0.0, 0.2, [255, 0, 0]);
        let centre = c.image.get(32, 32);
        assert!(centre[1] > 0 && centre[0] == 0, "{centre:?}");
        let edge = c.image.get(32, 18);
        assert!(edge[0] > 0 && edge[1] == 0, "{edge:?}");
        assert_eq!(c.image.get(0, 0), [0, 0, 0]);
    }
}
