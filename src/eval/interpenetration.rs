//! Interpenetration of the hand and the object, two ways (tables report cm³):
//!
//! - **Surface voxels inside the hand** — the grasp-synthesis literature's metric, which the
//!   paper's table 1 follows: ObMan's and GraspTTA's `intersect_vox(obj_mesh, hand_mesh,
//!   pitch=0.005)` (hassony2/obman_train `mano_train/netscripts/intersect.py`, hwjiang1510/GraspTTA
//!   `metric/intersect.py`) voxelises the object with trimesh's `voxelized(pitch)`, which marks
//!   the voxels that the (subdivided) object *surface* passes through and does not fill them,
//!   then counts the voxel centres inside the hand mesh, × pitch³. It is therefore a shell
//!   measure: a hand lying on the surface already counts about half the shell under it.
//! - **Intersection volume** — the volume of the hand inside the solid object: both bodies are
//!   [`Solid`]s that answer "is this point inside?" (primitives analytically, watertight meshes
//!   through a solid voxel grid built once by ray parity along z), counted on a regular grid of
//!   spacing `h` (cell centres) over the intersection of their bounding boxes, in the object
//!   frame; overlapping links count once (a union). A midpoint-rule estimate whose error shrinks
//!   with `h` (the tests state it on shapes with known overlap).

use crate::data::labels::LabelObject;
use crate::data::mesh::{MeshError, TriMesh};
use crate::data::objects::CollisionKind;
use crate::sim::hand_model::{HandModel, Shape};
use crate::sim::pose::Pose;
use crate::sim::rotation::isometry_from_xyz_rpy;
use nalgebra::{Isometry3, Point3};
use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use std::sync::Arc;

/// Default sampling spacing of the intersection volume (m): 1 mm.
pub const DEFAULT_RESOLUTION_M: f64 = 0.001;

/// Voxel pitch of the literature's surface-voxel metric (m): `pitch=0.005` in ObMan's and
/// GraspTTA's evaluation.
pub const SURFACE_VOXEL_PITCH_M: f64 = 0.005;

/// Centres (mesh frame, m) of the voxels of side `pitch` that the surface of `mesh` passes
/// through, found as trimesh's `voxelized(pitch)` finds them: every triangle is sampled on a
/// barycentric grid with steps no longer than `pitch` (its subdivision to edges ≤ `pitch`), and
/// each sample is rounded to the nearest multiple of `pitch`. Sorted, without duplicates.
pub fn surface_voxel_centres(mesh: &TriMesh, pitch: f64) -> Vec<Point3<f64>> {
    let mut cells = BTreeSet::new();
    let v = |i: u32| nalgebra::Vector3::from(mesh.vertices[i as usize]);
    for t in &mesh.triangles {
        let (a, b, c) = (v(t[0]), v(t[1]), v(t[2]));
        let longest = (b - a).norm().max((c - b).norm()).max((a - c).norm());
        // A degenerate or huge triangle is bounded by the mesh's own extent (checked finite
        // when the mesh was read); 10⁴ steps per edge cover a 50 m triangle at 5 mm.
        let n = ((longest / pitch).ceil() as usize).clamp(1, 10_000);
        for i in 0..=n {
            for j in 0..=n - i {
                let p = a + (b - a) * (i as f64 / n as f64) + (c - a) * (j as f64 / n as f64);
                cells.insert([0, 1, 2].map(|k| (p[k] / pitch).round() as i64));
            }
        }
    }
    cells
        .into_iter()
        .map(|c| Point3::new(c[0] as f64, c[1] as f64, c[2] as f64) * pitch)
        .collect()
}

/// A solid in its own frame (m).
#[derive(Clone, Debug)]
pub enum Solid {
    /// Box with half side lengths.
    Box {
        /// Half extents.
        half: [f64; 3],
    },
    /// Capsule along z: cylindrical half length and radius.
    Capsule {
        /// Radius.
        radius: f64,
        /// Half the length of the cylindrical part.
        half_length: f64,
    },
    /// Cylinder along z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half height.
        half_length: f64,
    },
    /// Sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A voxelised watertight mesh.
    Grid(Arc<SolidGrid>),
}

impl Solid {
    /// Whether `p` (solid frame) is inside.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        match self {
            Self::Box { half } => (0..3).all(|a| p[a].abs() <= half[a]),
            Self::Capsule {
                radius,
                half_length,
            } => {
                let z = p.z.clamp(-half_length, *half_length);
                p.x * p.x + p.y * p.y + (p.z - z) * (p.z - z) <= radius * radius
            }
            Self::Cylinder {
                radius,
                half_length,
            } => p.z.abs() <= *half_length && p.x * p.x + p.y * p.y <= radius * radius,
            Self::Sphere { radius } => p.coords.norm_squared() <= radius * radius,
            Self::Grid(g) => g.contains(p),
        }
    }

    /// Axis-aligned bounds in the solid frame: (min, max).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let sym = |h: [f64; 3]| ([-h[0], -h[1], -h[2]], h);
        match self {
            Self::Box { half } => sym(*half),
            Self::Capsule {
                radius,
                half_length,
            } => sym([*radius, *radius, half_length + radius]),
            Self::Cylinder {
                radius,
                half_length,
            } => sym([*radius, *radius, *half_length]),
            Self::Sphere { radius } => sym([*radius; 3]),
            Self::Grid(g) => g.bounds(),
        }
    }

    /// The solid of a hand-model shape; meshes are read relative to `base_dir` and voxelised at
    /// spacing `h`.
    pub fn from_shape(shape: &Shape, base_dir: &Path, h: f64) -> Result<Self, MeshError> {
        Ok(match shape {
            Shape::Box { size } => Self::Box {
                half: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
            },
            Shape::Capsule { radius, length } => Self::Capsule {
                radius: *radius,
                half_length: length / 2.0,
            },
            Shape::Cylinder { radius, length } => Self::Cylinder {
                radius: *radius,
                half_length: length / 2.0,
            },
            Shape::Sphere { radius } => Self::Sphere { radius: *radius },
            Shape::Mesh { file, scale } => {
                let path = base_dir.join(file);
                let mut mesh = if file.to_ascii_lowercase().ends_with(".stl") {
                    TriMesh::read_stl(&path)?
                } else {
                    TriMesh::read_obj(&path)?
                };
                for v in &mut mesh.vertices {
                    for a in 0..3 {
                        v[a] *= scale[a];
                    }
                }
                Self::Grid(Arc::new(SolidGrid::from_mesh(
                    &mesh,
                    h,
                    &path.display().to_string(),
                )?))
            }
        })
    }
}

/// A watertight mesh as occupied cells of a regular grid (cell centres tested by ray parity).
#[derive(Clone, Debug)]
pub struct SolidGrid {
    lo: [f64; 3],
    h: f64,
    n: [usize; 3],
    inside: Vec<bool>,
}

impl SolidGrid {
    /// Voxelises `mesh` at spacing `h` (m): for every column of cell centres a ray along +z
    /// crosses the triangles, and the cells between entry and exit crossings are inside. A grid
    /// beyond the machine's memory (a large mesh at a fine `h`) is refused, naming `file`.
    pub fn from_mesh(mesh: &TriMesh, h: f64, file: &str) -> Result<Self, MeshError> {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &mesh.vertices {
            for a in 0..3 {
                lo[a] = lo[a].min(v[a]);
                hi[a] = hi[a].max(v[a]);
            }
        }
        for a in 0..3 {
            lo[a] -= h;
            hi[a] += h;
        }
        let extent = [0, 1, 2].map(|a| ((hi[a] - lo[a]) / h).ceil());
        let cells = extent[0] * extent[1] * extent[2];
        let columns = extent[0] * extent[1];
        crate::memory::ensure_fits(
            &format!(
                "its interpenetration grid ({} × {} × {} cells at {} mm)",
                extent[0],
                extent[1],
                extent[2],
                h * 1e3
            ),
            cells + columns * std::mem::size_of::<Vec<u32>>() as f64,
        )
        .map_err(|e| MeshError {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        let n = extent.map(|e| e as usize);
        // Triangles bucketed by the columns their xy bounds cover.
        let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); n[0] * n[1]];
        let col = |x: f64, a: usize| ((x - lo[a]) / h - 0.5).floor();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let p = tri.map(|i| mesh.vertices[i as usize]);
            let i0 = col(p.iter().map(|v| v[0]).fold(f64::INFINITY, f64::min), 0).max(0.0);
            let i1 = col(p.iter().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max), 0) + 1.0;
            let j0 = col(p.iter().map(|v| v[1]).fold(f64::INFINITY, f64::min), 1).max(0.0);
            let j1 = col(p.iter().map(|v| v[1]).fold(f64::NEG_INFINITY, f64::max), 1) + 1.0;
            for i in i0 as usize..=(i1 as usize).min(n[0] - 1) {
                for j in j0 as usize..=(j1 as usize).min(n[1] - 1) {
                    buckets[i * n[1] + j].push(t as u32);
                }
            }
        }
        let mut inside = vec![false; n[0] * n[1] * n[2]];
        let mut crossings = Vec::new();
        for i in 0..n[0] {
            for j in 0..n[1] {
                // A tiny irrational offset keeps rays off vertices and edges on regular meshes.
                let x = lo[0] + (i as f64 + 0.5 + 1.3e-7) * h;
                let y = lo[1] + (j as f64 + 0.5 + 2.9e-7) * h;
                crossings.clear();
                for &t in &buckets[i * n[1] + j] {
                    let p = mesh.triangles[t as usize].map(|k| mesh.vertices[k as usize]);
                    if let Some(z) = vertical_crossing(&p, x, y) {
                        crossings.push(z);
                    }
                }
                crossings.sort_by(f64::total_cmp);
                for pair in crossings.chunks_exact(2) {
                    let k0 = ((pair[0] - lo[2]) / h - 0.5).ceil().max(0.0) as usize;
                    let k1 = ((pair[1] - lo[2]) / h - 0.5).floor();
                    if k1 < 0.0 {
                        continue;
                    }
                    for k in k0..=(k1 as usize).min(n[2] - 1) {
                        inside[(i * n[1] + j) * n[2] + k] = true;
                    }
                }
            }
        }
        Ok(Self { lo, h, n, inside })
    }

    /// Whether the cell holding `p` (mesh frame) is inside.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let mut idx = [0usize; 3];
        for a in 0..3 {
            let c = ((p[a] - self.lo[a]) / self.h).floor();
            if c < 0.0 || c >= self.n[a] as f64 {
                return false;
            }
            idx[a] = c as usize;
        }
        self.inside[(idx[0] * self.n[1] + idx[1]) * self.n[2] + idx[2]]
    }

    /// Grid bounds (mesh frame): (min, max).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let hi = [0, 1, 2].map(|a| self.lo[a] + self.n[a] as f64 * self.h);
        (self.lo, hi)
    }

    /// Volume of the occupied cells (m³).
    pub fn volume(&self) -> f64 {
        self.inside.iter().filter(|&&b| b).count() as f64 * self.h.powi(3)
    }
}

/// z where the vertical line through (x, y) crosses triangle `p`, if it does.
fn vertical_crossing(p: &[[f64; 3]; 3], x: f64, y: f64) -> Option<f64> {
    let d = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
    if d.abs() < 1e-18 {
        return None;
    }
    let u = ((x - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (y - p[0][1])) / d;
    let v = ((p[1][0] - p[0][0]) * (y - p[0][1]) - (x - p[0][0]) * (p[1][1] - p[0][1])) / d;
    (u >= 0.0 && v >= 0.0 && u + v <= 1.0)
        .then(|| p[0][2] + u * (p[1][2] - p[0][2]) + v * (p[2][2] - p[0][2]))
}

/// Which shapes of the hand model make up the hand's volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HandVolumeSource {
    /// The collision shapes (the project's own hand: capsules and a palm box).
    Collision,
    /// The visual meshes (e.g. the MANO link STLs of the reference URDF).
    Visual,
}

/// The hand as solids attached to its links.
#[derive(Clone, Debug)]
pub struct HandSolids {
    /// (model link index, shape frame in the link frame, solid).
    pub parts: Vec<(usize, Isometry3<f64>, Solid)>,
}

impl HandSolids {
    /// The solids of `model`'s collision or visual shapes; meshes relative to `base_dir`,
    /// voxelised at `h` (m).
    pub fn from_model(
        model: &HandModel,
        source: HandVolumeSource,
        base_dir: &Path,
        h: f64,
    ) -> Result<Self, MeshError> {
        let mut parts = Vec::new();
        for (l, link) in model.links.iter().enumerate() {
            let shapes = match source {
                HandVolumeSource::Collision => &link.collisions,
                HandVolumeSource::Visual => &link.visuals,
            };
            for c in shapes {
                let frame = isometry_from_xyz_rpy(c.origin.xyz, c.origin.rpy);
                parts.push((l, frame, Solid::from_shape(&c.shape, base_dir, h)?));
            }
        }
        if parts.is_empty() {
            return Err(MeshError {
                file: model.name.clone(),
                message: format!("the hand model has no {source:?} shapes to measure"),
            });
        }
        Ok(Self { parts })
    }

    /// Volume (m³) of the hand inside `object` posed at `object_pose` (world), the hand's links
    /// at `link_poses` (world, model link order), counted at spacing `h` (m).
    pub fn volume_inside(
        &self,
        link_poses: &[Isometry3<f64>],
        object: &Solid,
        object_pose: &Isometry3<f64>,
        h: f64,
    ) -> f64 {
        volume_of(&self.posed_in(link_poses, object_pose), object, h)
    }

    /// The literature's interpenetration (m³): the object's surface voxel centres `centres`
    /// (object frame, from [`surface_voxel_centres`] at `pitch`) that lie inside the hand, the
    /// object posed at `object_pose` and the links at `link_poses` (world), × `pitch`³.
    pub fn surface_voxels_inside(
        &self,
        link_poses: &[Isometry3<f64>],
        centres: &[Point3<f64>],
        object_pose: &Isometry3<f64>,
        pitch: f64,
    ) -> f64 {
        surface_voxels_of(&self.posed_in(link_poses, object_pose), centres, pitch)
    }

    /// Every part placed in the frame of the object at `object_pose`, links at `link_poses`.
    fn posed_in(
        &self,
        link_poses: &[Isometry3<f64>],
        object_pose: &Isometry3<f64>,
    ) -> Vec<PosedSolid<'_>> {
        let to_object = object_pose.inverse();
        self.parts
            .iter()
            .map(|(l, frame, s)| {
                let in_object = to_object * link_poses[*l] * frame;
                let (lo, hi) = transformed_bounds(&in_object, s.bounds());
                PosedSolid {
                    to_solid: in_object.inverse(),
                    solid: s,
                    lo,
                    hi,
                }
            })
            .collect()
    }
}

/// Volume (m³) of the union of `posed` (object frame) inside `object`, counted at spacing `h`.
fn volume_of(posed: &[PosedSolid], object: &Solid, h: f64) -> f64 {
    let (olo, ohi) = object.bounds();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in posed {
        for a in 0..3 {
            lo[a] = lo[a].min(p.lo[a]);
            hi[a] = hi[a].max(p.hi[a]);
        }
    }
    for a in 0..3 {
        lo[a] = lo[a].max(olo[a]);
        hi[a] = hi[a].min(ohi[a]);
        if hi[a] <= lo[a] {
            return 0.0;
        }
    }
    let n = [0, 1, 2].map(|a| ((hi[a] - lo[a]) / h).ceil() as usize);
    let mut count = 0usize;
    for i in 0..n[0] {
        let x = lo[0] + (i as f64 + 0.5) * h;
        for j in 0..n[1] {
            let y = lo[1] + (j as f64 + 0.5) * h;
            for k in 0..n[2] {
                let p = Point3::new(x, y, lo[2] + (k as f64 + 0.5) * h);
                if !object.contains(&p) {
                    continue;
                }
                if posed.iter().any(|s| s.contains(&p)) {
                    count += 1;
                }
            }
        }
    }
    count as f64 * h.powi(3)
}

/// The `centres` (object frame) inside the union of `posed`, as a volume: count × `pitch`³ (m³).
fn surface_voxels_of(posed: &[PosedSolid], centres: &[Point3<f64>], pitch: f64) -> f64 {
    let inside = centres
        .iter()
        .filter(|p| posed.iter().any(|s| s.contains(p)))
        .count();
    inside as f64 * pitch.powi(3)
}

/// Both measures of one pose (cm³).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interpenetration {
    /// The literature's surface-voxel measure (the paper's table 1).
    pub surface_voxels_cm3: f64,
    /// The hand volume inside the solid object.
    pub volume_cm3: f64,
}

impl Interpenetration {
    /// Not measured (no probe, or an object without a solid).
    pub const NOT_MEASURED: Self = Self {
        surface_voxels_cm3: f64::NAN,
        volume_cm3: f64::NAN,
    };
}

/// The metrics set up for one evaluation: the hand's solids and, per object, its solid and its
/// surface voxel centres.
pub struct InterpenetrationProbe {
    hand: HandSolids,
    objects: HashMap<u32, (Solid, Vec<Point3<f64>>)>,
    resolution: f64,
}

impl InterpenetrationProbe {
    /// Builds the solids of `objects` (full-resolution meshes from `data_dir`) sampled at
    /// `resolution` (m) and their surface voxels at [`SURFACE_VOXEL_PITCH_M`], and keeps `hand`.
    pub fn new<'a>(
        hand: HandSolids,
        objects: impl IntoIterator<Item = &'a LabelObject>,
        data_dir: Option<&Path>,
        resolution: f64,
    ) -> Result<Self, MeshError> {
        let mut solids = HashMap::new();
        for o in objects {
            if let std::collections::hash_map::Entry::Vacant(e) = solids.entry(o.id) {
                let mesh = full_resolution_mesh(o, data_dir)?;
                let solid = object_solid(o, mesh.as_ref(), resolution)?;
                let centres = object_surface_voxels(o, mesh.as_ref(), SURFACE_VOXEL_PITCH_M);
                e.insert((solid, centres));
            }
        }
        Ok(Self {
            hand,
            objects: solids,
            resolution,
        })
    }

    /// Both measures for object `object_id`: links at `link_poses` (world), the object at
    /// `object_pose` (world).
    pub fn measure(
        &self,
        object_id: u32,
        link_poses: &[Isometry3<f64>],
        object_pose: Pose,
    ) -> Interpenetration {
        let Some((solid, centres)) = self.objects.get(&object_id) else {
            return Interpenetration::NOT_MEASURED;
        };
        let posed = self.hand.posed_in(link_poses, &object_pose.isometry());
        Interpenetration {
            surface_voxels_cm3: surface_voxels_of(&posed, centres, SURFACE_VOXEL_PITCH_M) * 1e6,
            volume_cm3: volume_of(&posed, solid, self.resolution) * 1e6,
        }
    }
}

/// The object's full-resolution mesh, read once for both measures: the explicit mesh of a user
/// object, else `data_dir/ycb/<name>/textured_meshlab.obj` — required for mesh objects, used
/// when it exists for objects simulated as primitives (the literature measures the real mesh).
/// `None`: a primitive without a mesh file, or no data directory.
fn full_resolution_mesh(
    object: &LabelObject,
    data_dir: Option<&Path>,
) -> Result<Option<TriMesh>, MeshError> {
    if let Some(p) = &object.mesh {
        return TriMesh::read_obj(p).map(Some);
    }
    let Some(dir) = data_dir else {
        return Ok(None);
    };
    let path =
        crate::data::data_dir::object_mesh_dir(dir, &object.name).join("textured_meshlab.obj");
    match object.collision {
        CollisionKind::Mesh | CollisionKind::AlignedMesh => TriMesh::read_obj(&path).map(Some),
        CollisionKind::Cylinder | CollisionKind::Box if path.is_file() => {
            TriMesh::read_obj(&path).map(Some)
        }
        CollisionKind::Cylinder | CollisionKind::Box => Ok(None),
    }
}

/// The object's surface voxel centres at `pitch` (object frame): of its full-resolution `mesh`,
/// else of the primitive's own surface.
fn object_surface_voxels(
    object: &LabelObject,
    mesh: Option<&TriMesh>,
    pitch: f64,
) -> Vec<Point3<f64>> {
    if let Some(m) = mesh {
        return surface_voxel_centres(m, pitch);
    }
    let d = object.dims;
    let primitive = match object.collision {
        CollisionKind::Cylinder => TriMesh::cylinder(d[0], d[1] / 2.0, 64),
        _ => TriMesh::cuboid([d[0] / 2.0, d[1] / 2.0, d[2] / 2.0]),
    };
    surface_voxel_centres(&primitive, pitch)
}

/// The object's solid for the intersection volume: its primitive, or its full-resolution `mesh`
/// (see [`InterpenetrationProbe::new`]) voxelised at `h`; a mesh object needs the mesh.
fn object_solid(object: &LabelObject, mesh: Option<&TriMesh>, h: f64) -> Result<Solid, MeshError> {
    let d = object.dims;
    Ok(match object.collision {
        CollisionKind::Cylinder => Solid::Cylinder {
            radius: d[0],
            half_length: d[1] / 2.0,
        },
        CollisionKind::Box => Solid::Box {
            half: [d[0] / 2.0, d[1] / 2.0, d[2] / 2.0],
        },
        CollisionKind::Mesh | CollisionKind::AlignedMesh => {
            let mesh = mesh.ok_or_else(|| MeshError {
                file: format!("ycb/{}/textured_meshlab.obj", object.name),
                message: "the interpenetration metric needs the object mesh but no data directory was given (--data DIR or DGRASP_DATA)".into(),
            })?;
            let file = object.mesh.as_ref().map_or_else(
                || format!("ycb/{}/textured_meshlab.obj", object.name),
                |m| m.display().to_string(),
            );
            Solid::Grid(Arc::new(SolidGrid::from_mesh(mesh, h, &file)?))
        }
    })
}

/// A hand solid placed in the object frame, with its bounds there.
struct PosedSolid<'a> {
    to_solid: Isometry3<f64>,
    solid: &'a Solid,
    lo: [f64; 3],
    hi: [f64; 3],
}

impl PosedSolid<'_> {
    /// Whether `p` (object frame) is inside this part.
    fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|a| p[a] >= self.lo[a] && p[a] <= self.hi[a])
            && self.solid.contains(&(self.to_solid * p))
    }
}

/// Bounds of a box (`bounds` in its frame) after `iso`.
fn transformed_bounds(
    iso: &Isometry3<f64>,
    (lo, hi): ([f64; 3], [f64; 3]),
) -> ([f64; 3], [f64; 3]) {
    let mut out_lo = [f64::INFINITY; 3];
    let mut out_hi = [f64::NEG_INFINITY; 3];
    for c in 0..8 {
        let p = Point3::new(
            if c & 1 == 0 { lo[0] } else { hi[0] },
            if c & 2 == 0 { lo[1] } else { hi[1] },
            if c & 4 == 0 { lo[2] } else { hi[2] },
        );
        let q = iso * p;
        for a in 0..3 {
            out_lo[a] = out_lo[a].min(q[a]);
            out_hi[a] = out_hi[a].max(q[a]);
        }
    }
    (out_lo, out_hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn one_part(solid: Solid) -> HandSolids {
        HandSolids {
            parts: vec![(0, Isometry3::identity(), solid)],
        }
    }

    #[test]
    fn voxelised_box_has_the_box_volume() {
        let g = SolidGrid::from_mesh(&TriMesh::cuboid([0.02, 0.015, 0.01]), 0.001, "box").unwrap();
        let exact = 0.04 * 0.03 * 0.02;
        assert!((g.volume() - exact).abs() / exact < 0.02, "{}", g.volume());
        assert!(g.contains(&Point3::new(0.019, -0.014, 0.009)));
        assert!(!g.contains(&Point3::new(0.022, 0.0, 0.0)));
    }

    #[test]
    fn box_link_embedded_5_mm_into_a_box_object() {
        // A 2 cm cube link whose lower 5 mm sit inside a 10 cm box object: 2 cm³.
        let link = one_part(Solid::Box { half: [0.01; 3] });
        let object = Solid::Box { half: [0.05; 3] };
        let pose = Isometry3::translation(0.013, -0.021, 0.05 + 0.01 - 0.005);
        let v = link.volume_inside(&[pose], &object, &Isometry3::identity(), 0.0005);
        assert!((v * 1e6 - 2.0).abs() < 0.02, "{} cm³", v * 1e6);
        // The same with the object as a voxelised mesh and both bodies rotated together.
        let mesh = Solid::Grid(Arc::new(
            SolidGrid::from_mesh(&TriMesh::cuboid([0.05; 3]), 0.0005, "box").unwrap(),
        ));
        let turn = Isometry3::from_parts(
            nalgebra::Translation3::new(0.3, 0.1, 0.6),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.5, 0.8)),
        );
        let v = link.volume_inside(&[turn * pose], &mesh, &turn, 0.0005);
        assert!((v * 1e6 - 2.0).abs() < 0.1, "{} cm³", v * 1e6);
    }

    #[test]
    fn surface_voxels_of_a_cube_are_its_shell_of_grid_cells() {
        // A 10 cm cube at 5 mm: the grid points on its faces, 21³ − 19³ of them.
        let centres = surface_voxel_centres(&TriMesh::cuboid([0.05; 3]), 0.005);
        assert_eq!(centres.len(), 21usize.pow(3) - 19usize.pow(3));
        assert!(centres
            .iter()
            .all(|p| (0..3).any(|a| (p[a].abs() - 0.05).abs() < 1e-12)));
        // A cylinder's shell: every centre within a voxel of its surface.
        let cyl = surface_voxel_centres(&TriMesh::cylinder(0.03, 0.05, 64), 0.005);
        let half_diag = 0.005 * 3f64.sqrt() / 2.0;
        let to_surface = |p: &Point3<f64>| {
            let (rho, z) = (p.x.hypot(p.y), p.z.abs());
            if rho <= 0.03 && z <= 0.05 {
                (0.03 - rho).min(0.05 - z)
            } else {
                (rho - 0.03).max(0.0).hypot((z - 0.05).max(0.0))
            }
        };
        assert!(!cyl.is_empty() && cyl.iter().all(|p| to_surface(p) <= half_diag + 1e-9));
    }

    #[test]
    fn a_link_lying_on_a_face_counts_the_shell_cells_under_it() {
        // A 2 cm × 2.5 cm × 2.5 cm box link centred on the +x face of a 10 cm cube: the face's
        // grid points with |y|, |z| ≤ 1.25 cm, 5 × 5 of them, × (5 mm)³ = 3.125 cm³, whether the
        // link sinks 1 cm into the cube or only covers the surface.
        let link = one_part(Solid::Box {
            half: [0.01, 0.0125, 0.0125],
        });
        let centres = surface_voxel_centres(&TriMesh::cuboid([0.05; 3]), 0.005);
        for depth in [0.01, 0.0001] {
            let pose = Isometry3::translation(0.05 + 0.01 - depth, 0.0, 0.0);
            let v = link.surface_voxels_inside(&[pose], &centres, &Isometry3::identity(), 0.005);
            assert!((v * 1e6 - 3.125).abs() < 1e-9, "{} cm³", v * 1e6);
        }
        // Clear of the surface: nothing.
        let away = Isometry3::translation(0.07, 0.0, 0.0);
        let v = link.surface_voxels_inside(&[away], &centres, &Isometry3::identity(), 0.005);
        assert_eq!(v, 0.0);
    }

    #[test]
    fn capsule_fully_inside_counts_its_volume_and_outside_counts_nothing() {
        let r: f64 = 0.009;
        let l: f64 = 0.03;
        let exact = std::f64::consts::PI * r * r * l + 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        let link = one_part(Solid::Capsule {
            radius: r,
            half_length: l / 2.0,
        });
        let object = Solid::Sphere { radius: 0.1 };
        let inside = link.volume_inside(
            &[Isometry3::identity()],
            &object,
            &Isometry3::identity(),
            0.0005,
        );
        assert!((inside - exact).abs() / exact < 0.03, "{inside} vs {exact}");
        let away = Isometry3::translation(0.2, 0.0, 0.0);
        let outside = link.volume_inside(&[away], &object, &Isometry3::identity(), 0.0005);
        assert_eq!(outside, 0.0);
    }

    #[test]
    fn overlapping_links_count_once() {
        let hand = HandSolids {
            parts: vec![
                (0, Isometry3::identity(), Solid::Box { half: [0.01; 3] }),
                (0, Isometry3::identity(), Solid::Box { half: [0.01; 3] }),
            ],
        };
        let object = Solid::Box { half: [0.05; 3] };
        let v = hand.volume_inside(
            &[Isometry3::identity()],
            &object,
            &Isometry3::identity(),
            0.001,
        );
        assert!((v * 1e6 - 8.0).abs() < 0.01, "{} cm³", v * 1e6);
    }

    #[test]
    fn stl_binary_and_ascii_read_the_same_triangle() {
        let mut bin = vec![0u8; 80];
        bin.extend_from_slice(&1u32.to_le_bytes());
        bin.extend_from_slice(&[0u8; 12]);
        for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]] {
            for c in v {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
        bin.extend_from_slice(&[0u8; 2]);
        let a = TriMesh::parse_stl(&bin, "t.stl").unwrap();
        let text = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0.5\nendloop\nendfacet\nendsolid t\n";
        let b = TriMesh::parse_stl(text.as_bytes(), "t.stl").unwrap();
        assert_eq!(a, b);
        let e = TriMesh::parse_stl(b"solid t\nvertex 1 2\n", "bad.stl").unwrap_err();
        assert!(e.to_string().contains("bad.stl") && e.to_string().contains("line 2"));
    }
}
