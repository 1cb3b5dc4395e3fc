//! Triangle meshes from Wavefront OBJ and STL files, and the collision shapes built from them.
//!
//! Units as in the file (the YCB meshes are in metres, object frame). Errors name the file and
//! the line or what was expected.

use crate::data::labels::LabelObject;
use crate::data::objects::CollisionKind;
use crate::sim::object::{ObjectGeometry, ObjectInertia, ObjectSpec};
use rapier3d::prelude::{SharedShape, TriMeshFlags, Vector};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// A triangle mesh: vertices (m) and triangles (vertex indices).
#[derive(Clone, Debug, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
}

/// Largest vertex coordinate a mesh may have (m).
pub const MAX_MESH_COORDINATE: f64 = 10.0;

/// Largest mesh file read (64 MiB, about three million OBJ vertices; the YCB meshes are under
/// 0.2 MiB): a larger one is refused before it is read.
pub const MAX_MESH_FILE_BYTES: u64 = 64 << 20;

/// An error reading or using a mesh, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct MeshError {
    /// The mesh file.
    pub file: String,
    /// What went wrong / what was expected.
    pub message: String,
}

impl TriMesh {
    /// Reads an OBJ file: `v x y z [r g b]` and `f` lines (`i`, `i/t`, `i//n`, `i/t/n`, negative
    /// indices allowed, polygons fanned into triangles); everything else is ignored.
    pub fn read_obj(path: &Path) -> Result<Self, MeshError> {
        let file = path.display().to_string();
        let text = crate::io::input::read_input_text(path, MAX_MESH_FILE_BYTES).map_err(|e| {
            MeshError {
                file: file.clone(),
                message: format!("cannot read mesh: {e}"),
            }
        })?;
        Self::parse_obj(&text, &file)
    }

    /// Parses OBJ text; `file` names the source in errors.
    pub fn parse_obj(text: &str, file: &str) -> Result<Self, MeshError> {
        let err = |line: usize, message: String| MeshError {
            file: file.to_string(),
            message: format!("line {line}: {message}"),
        };
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for (n, raw) in text.lines().enumerate() {
            let line = n + 1;
            let mut it = raw.split_whitespace();
            match it.next() {
                Some("v") => {
                    let c: Vec<f64> = it
                        .take(3)
                        .map(|t| t.parse::<f64>())
                        .collect::<Result<_, _>>()
                        .map_err(|_| err(line, format!("expected 'v x y z', got '{raw}'")))?;
                    if c.len() != 3 || c.iter().any(|v| !v.is_finite()) {
                        return Err(err(
                            line,
                            format!("expected three finite coordinates, got '{raw}'"),
                        ));
                    }
                    vertices.push([c[0], c[1], c[2]]);
                }
                Some("f") => {
                    let mut idx = Vec::new();
                    for tok in it {
                        let first = tok.split('/').next().unwrap_or("");
                        let i: i64 = first
                            .parse()
                            .map_err(|_| err(line, format!("bad face index '{tok}'")))?;
                        let resolved = if i > 0 {
                            i - 1
                        } else {
                            vertices.len() as i64 + i
                        };
                        if i == 0 || resolved < 0 || resolved >= vertices.len() as i64 {
                            return Err(err(
                                line,
                                format!(
                                    "face index {i} out of range (1..={} vertices so far)",
                                    vertices.len()
                                ),
                            ));
                        }
                        idx.push(resolved as u32);
                    }
                    if idx.len() < 3 {
                        return Err(err(
                            line,
                            format!("a face needs at least 3 vertices, got '{raw}'"),
                        ));
                    }
                    for k in 1..idx.len() - 1 {
                        triangles.push([idx[0], idx[k], idx[k + 1]]);
                    }
                }
                _ => {}
            }
        }
        if triangles.is_empty() {
            return Err(MeshError {
                file: file.to_string(),
                message: format!("empty mesh: {} vertices and no faces", vertices.len()),
            });
        }
        let mesh = Self {
            vertices,
            triangles,
        };
        mesh.check_coordinates(file)?;
        let extent = mesh.extent();
        if extent.iter().filter(|e| **e > 1e-9).count() < 3 {
            return Err(MeshError {
                file: file.to_string(),
                message: format!("degenerate mesh: it spans {extent:?} m, expected a solid (non-zero extent on all three axes)"),
            });
        }
        Ok(mesh)
    }

    /// Reads an STL file, binary or ASCII (`solid … facet … vertex x y z …`); vertices are not
    /// merged (every triangle has its own three), which is all volume sampling needs.
    pub fn read_stl(path: &Path) -> Result<Self, MeshError> {
        let file = path.display().to_string();
        let bytes =
            crate::io::input::read_input(path, MAX_MESH_FILE_BYTES).map_err(|e| MeshError {
                file: file.clone(),
                message: format!("cannot read mesh: {e}"),
            })?;
        Self::parse_stl(&bytes, &file)
    }

    /// Parses STL bytes; `file` names the source in errors.
    pub fn parse_stl(bytes: &[u8], file: &str) -> Result<Self, MeshError> {
        let err = |message: String| MeshError {
            file: file.to_string(),
            message,
        };
        let binary_len = bytes
            .get(80..84)
            .map(|b| 84 + 50 * u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        let mut vertices = Vec::new();
        if binary_len == Some(bytes.len()) {
            for tri in bytes[84..].chunks_exact(50) {
                for k in 0..3 {
                    let mut v = [0.0; 3];
                    for (a, c) in v.iter_mut().enumerate() {
                        let o = 12 + 12 * k + 4 * a;
                        *c =
                            f32::from_le_bytes([tri[o], tri[o + 1], tri[o + 2], tri[o + 3]]) as f64;
                    }
                    vertices.push(v);
                }
            }
        } else {
            let text = std::str::from_utf8(bytes).map_err(|_| {
                err(format!(
                    "neither binary STL (expected {} bytes from the triangle count, found {}) nor ASCII text",
                    binary_len.unwrap_or(84),
                    bytes.len()
                ))
            })?;
            for (n, raw) in text.lines().enumerate() {
                let mut it = raw.split_whitespace();
                if it.next() == Some("vertex") {
                    let c: Vec<f64> = it.take(3).filter_map(|t| t.parse().ok()).collect();
                    if c.len() != 3 {
                        return Err(err(format!(
                            "line {}: expected `vertex x y z` with three numbers",
                            n + 1
                        )));
                    }
                    vertices.push([c[0], c[1], c[2]]);
                }
            }
            if vertices.len() % 3 != 0 {
                return Err(err(format!(
                    "{} vertices, expected three per facet",
                    vertices.len()
                )));
            }
        }
        if vertices.is_empty() {
            return Err(err("no triangles".into()));
        }
        let triangles = (0..vertices.len() as u32 / 3)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect();
        let mesh = Self {
            vertices,
            triangles,
        };
        mesh.check_coordinates(file)?;
        Ok(mesh)
    }

    /// Every vertex finite and within [`MAX_MESH_COORDINATE`] of the origin (a hand link or a
    /// graspable object; larger values are a units error or a crafted file, and would size the
    /// interpenetration grids beyond memory).
    fn check_coordinates(&self, file: &str) -> Result<(), MeshError> {
        for (i, v) in self.vertices.iter().enumerate() {
            if v.iter()
                .any(|c| !c.is_finite() || c.abs() > MAX_MESH_COORDINATE)
            {
                return Err(MeshError {
                    file: file.to_string(),
                    message: format!(
                        "vertex {i} at {v:?}: expected finite coordinates within ±{MAX_MESH_COORDINATE} m"
                    ),
                });
            }
        }
        Ok(())
    }

    /// A closed box with half extents `h` centred at the origin (12 outward triangles).
    pub fn cuboid(h: [f64; 3]) -> Self {
        let vertices = (0..8)
            .map(|c| {
                [
                    if c & 1 == 0 { -h[0] } else { h[0] },
                    if c & 2 == 0 { -h[1] } else { h[1] },
                    if c & 4 == 0 { -h[2] } else { h[2] },
                ]
            })
            .collect();
        let quads: [[u32; 4]; 6] = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Self {
            vertices,
            triangles,
        }
    }

    /// A closed cylinder of `radius` along z from −`half_length` to `half_length`, its side cut
    /// into `segments` (≥ 3) facets, centred at the origin, outward triangles.
    pub fn cylinder(radius: f64, half_length: f64, segments: usize) -> Self {
        let n = segments.max(3);
        let mut vertices = vec![[0.0, 0.0, -half_length], [0.0, 0.0, half_length]];
        for k in 0..n {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            let (x, y) = (radius * a.cos(), radius * a.sin());
            vertices.push([x, y, -half_length]);
            vertices.push([x, y, half_length]);
        }
        let mut triangles = Vec::with_capacity(4 * n);
        for k in 0..n as u32 {
            let next = (k + 1) % n as u32;
            let (b0, t0, b1, t1) = (2 + 2 * k, 3 + 2 * k, 2 + 2 * next, 3 + 2 * next);
            triangles.push([0, b1, b0]);
            triangles.push([1, t0, t1]);
            triangles.push([b0, b1, t1]);
            triangles.push([b0, t1, t0]);
        }
        Self {
            vertices,
            triangles,
        }
    }

    /// Size of the axis-aligned bounding box (m).
    pub fn extent(&self) -> [f64; 3] {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &self.vertices {
            for a in 0..3 {
                lo[a] = lo[a].min(v[a]);
                hi[a] = hi[a].max(v[a]);
            }
        }
        [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
    }

    fn points(&self) -> Vec<Vector> {
        self.vertices
            .iter()
            .map(|v| Vector::new(v[0] as f32, v[1] as f32, v[2] as f32))
            .collect()
    }
}

/// How a mesh becomes a collision shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshCollision {
    /// The convex hull of the vertices (fast, fills concavities).
    ConvexHull,
    /// A convex decomposition (parry's VHACD), cached per file for the process.
    ConvexDecomposition,
    /// The triangle mesh itself, as the reference collides it (`addMesh`,
    /// `dgrasp_test/Environment.hpp:214`): concavities stay open; a surface without a volume,
    /// so a link wholly inside it touches nothing.
    TriMesh,
}

type ShapeCache = Mutex<HashMap<(PathBuf, MeshCollision), SharedShape>>;

fn shape_cache() -> &'static ShapeCache {
    static CACHE: OnceLock<ShapeCache> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The collision shape of a mesh file, built once per process and file.
pub fn mesh_shape(path: &Path, mode: MeshCollision) -> Result<SharedShape, MeshError> {
    let key = (path.to_path_buf(), mode);
    if let Some(s) = shape_cache().lock().expect("cache lock").get(&key) {
        return Ok(s.clone());
    }
    let mesh = TriMesh::read_obj(path)?;
    let file = path.display().to_string();
    let shape = match mode {
        MeshCollision::ConvexHull => {
            SharedShape::convex_hull(&mesh.points()).ok_or_else(|| MeshError {
                file: file.clone(),
                message: "degenerate mesh: no convex hull (all points coplanar?)".into(),
            })?
        }
        MeshCollision::ConvexDecomposition => {
            SharedShape::convex_decomposition(&mesh.points(), &mesh.triangles)
        }
        MeshCollision::TriMesh => SharedShape::trimesh_with_flags(
            mesh.points(),
            mesh.triangles.clone(),
            TriMeshFlags::FIX_INTERNAL_EDGES,
        )
        .map_err(|e| MeshError {
            file: file.clone(),
            message: format!("not a usable triangle mesh: {e}"),
        })?,
    };
    shape_cache()
        .lock()
        .expect("cache lock")
        .insert(key, shape.clone());
    Ok(shape)
}

/// The simulation object of a label: its primitive, or its mesh found under
/// `data_dir/ycb/<name>/` (file chosen by collision kind).
pub fn object_spec(
    object: &LabelObject,
    data_dir: Option<&Path>,
    mesh_mode: MeshCollision,
    inertia: ObjectInertia,
) -> Result<ObjectSpec, MeshError> {
    let geometry = match object.collision {
        CollisionKind::Cylinder => ObjectGeometry::Cylinder {
            radius: object.dims[0],
            height: object.dims[1],
        },
        CollisionKind::Box => ObjectGeometry::Box { size: object.dims },
        CollisionKind::Mesh | CollisionKind::AlignedMesh => {
            if let Some(path) = &object.mesh {
                return Ok(ObjectSpec {
                    geometry: ObjectGeometry::Shape(mesh_shape(path, mesh_mode)?),
                    mass: object.mass,
                    inertia,
                });
            }
            let name = object
                .collision
                .mesh_file()
                .expect("mesh kinds have a file");
            let dir = data_dir.ok_or_else(|| MeshError {
                file: format!("ycb/{}/{name}", object.name),
                message: "object needs a mesh but no data directory was given (--data DIR or DGRASP_DATA)".into(),
            })?;
            let path = crate::data::data_dir::object_mesh_dir(dir, &object.name).join(name);
            ObjectGeometry::Shape(mesh_shape(&path, mesh_mode)?)
        }
    };
    Ok(ObjectSpec {
        geometry,
        mass: object.mass,
        inertia,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertices_far_away_or_not_finite_are_refused_in_obj_and_stl() {
        let obj = |v: &str| format!("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 {v}\nf 1 2 3\nf 1 2 4\n");
        assert!(TriMesh::parse_obj(&obj("0.1"), "ok.obj").is_ok());
        let e = TriMesh::parse_obj(&obj("1e6"), "far.obj").unwrap_err();
        assert!(e.file == "far.obj" && e.message.contains("vertex 3"), "{e}");
        assert!(TriMesh::parse_obj(&obj("nan"), "nan.obj").is_err());
        let stl = |z: &str| {
            format!("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 {z}\nendloop\nendfacet\nendsolid t\n")
        };
        assert!(TriMesh::parse_stl(stl("0").as_bytes(), "ok.stl").is_ok());
        for z in ["1e6", "nan", "inf"] {
            let e = TriMesh::parse_stl(stl(z).as_bytes(), "bad.stl").unwrap_err();
            assert!(e.message.contains("vertex 2"), "{z}: {e}");
        }
    }
}
