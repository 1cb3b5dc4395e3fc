//! Triangle meshes for viewing: flat-shaded (every triangle has its own three vertices and its
//! face normal), tessellated from primitives or taken from a mesh file. Units m, local frame.

use crate::data::mesh::TriMesh;
use nalgebra::{Point3, Vector3};

/// A flat-shaded triangle mesh in its local frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ViewMesh {
    /// Vertex positions (m), three per triangle.
    pub positions: Vec<[f32; 3]>,
    /// Vertex normals (unit), the face normal of each vertex's triangle.
    pub normals: Vec<[f32; 3]>,
}

impl ViewMesh {
    /// Number of triangles.
    pub fn triangles(&self) -> usize {
        self.positions.len() / 3
    }

    /// Appends triangle (a, b, c), counter-clockwise seen from outside.
    pub fn push(&mut self, a: Point3<f64>, b: Point3<f64>, c: Point3<f64>) {
        let n = (b - a).cross(&(c - a));
        let n = if n.norm() > 0.0 {
            n.normalize()
        } else {
            Vector3::z()
        };
        for p in [a, b, c] {
            self.positions.push([p.x as f32, p.y as f32, p.z as f32]);
            self.normals.push([n.x as f32, n.y as f32, n.z as f32]);
        }
    }

    /// A box with half extents `h`, centred at the origin.
    pub fn cuboid(h: [f64; 3]) -> Self {
        Self::from_trimesh(&TriMesh::cuboid(h))
    }

    /// A surface of revolution about z through `profile` rows (z, radius), top to bottom, with
    /// `segments` around; rows of radius 0 are poles.
    pub fn revolve(profile: &[(f64, f64)], segments: usize) -> Self {
        let mut m = Self::default();
        let at = |(z, rho): (f64, f64), s: usize| {
            let phi = 2.0 * std::f64::consts::PI * s as f64 / segments as f64;
            Point3::new(rho * phi.cos(), rho * phi.sin(), z)
        };
        for w in profile.windows(2) {
            for s in 0..segments {
                let (a, b) = (at(w[0], s), at(w[1], s));
                let (c, d) = (at(w[1], s + 1), at(w[0], s + 1));
                if w[1].1 > 0.0 {
                    m.push(a, b, c);
                }
                if w[0].1 > 0.0 {
                    m.push(a, c, d);
                }
            }
        }
        m
    }

    /// A capsule along z (cylindrical half length `half`, radius `r`); a sphere when `half` is 0.
    pub fn capsule(r: f64, half: f64, segments: usize) -> Self {
        let q = (segments / 4).max(2);
        let angle = |i: usize| std::f64::consts::FRAC_PI_2 * i as f64 / q as f64;
        let mut profile: Vec<(f64, f64)> = (0..=q)
            .map(|i| (half + r * angle(i).cos(), r * angle(i).sin()))
            .collect();
        profile.extend(
            (0..=q)
                .rev()
                .map(|i| (-half - r * angle(i).cos(), r * angle(i).sin())),
        );
        Self::revolve(&profile, segments)
    }

    /// A cylinder along z (half height `half`, radius `r`).
    pub fn cylinder(r: f64, half: f64, segments: usize) -> Self {
        Self::revolve(
            &[(half, 0.0), (half, r), (-half, r), (-half, 0.0)],
            segments,
        )
    }

    /// A triangle mesh as read from a file.
    pub fn from_trimesh(mesh: &TriMesh) -> Self {
        let mut m = Self::default();
        let p = |i: u32| {
            let v = mesh.vertices[i as usize];
            Point3::new(v[0], v[1], v[2])
        };
        for t in &mesh.triangles {
            m.push(p(t[0]), p(t[1]), p(t[2]));
        }
        m
    }

    /// Axis-aligned bounds of the vertices: (min, max).
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &self.positions {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Signed volume by the divergence theorem: positive and exact-ish for closed outward meshes.
    fn volume(m: &ViewMesh) -> f64 {
        m.positions
            .chunks(3)
            .map(|t| {
                let a = Vector3::new(t[0][0] as f64, t[0][1] as f64, t[0][2] as f64);
                let b = Vector3::new(t[1][0] as f64, t[1][1] as f64, t[1][2] as f64);
                let c = Vector3::new(t[2][0] as f64, t[2][1] as f64, t[2][2] as f64);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn tessellations_are_closed_and_outward() {
        let b = volume(&ViewMesh::cuboid([0.1, 0.2, 0.3]));
        assert!((b - 0.048).abs() < 1e-6, "{b}");
        let r: f64 = 0.01;
        let h: f64 = 0.02;
        let exact =
            std::f64::consts::PI * r * r * 2.0 * h + 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        let c = volume(&ViewMesh::capsule(r, h, 24));
        assert!(c > 0.9 * exact && c < exact, "{c} vs {exact}");
        let cy = volume(&ViewMesh::cylinder(r, h, 24));
        let exact = std::f64::consts::PI * r * r * 2.0 * h;
        assert!(cy > 0.95 * exact && cy < exact, "{cy} vs {exact}");
    }
}
