//! The object catalogue: the 21 DexYCB objects (the project's own table,
//! `assets/objects/dexycb_objects.csv`) and the project's demo primitives
//! (`assets/objects/demo_objects.csv`, ids from 101).

use serde::{Deserialize, Serialize};

/// Collision geometry kind of a catalogue object (the reference's `obj_type` codes 0–3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionKind {
    /// 0: primitive cylinder (radius, height) along the object z axis.
    Cylinder,
    /// 1: primitive box (x, y, z size).
    Box,
    /// 2: decimated mesh `ycb/<name>/textured_meshlab_quart.obj`.
    Mesh,
    /// 3: primitive-aligned mesh `ycb/<name>/mesh_aligned.obj`.
    AlignedMesh,
}

impl CollisionKind {
    /// From the reference's integer code.
    pub fn from_code(code: i64) -> Option<Self> {
        match code {
            0 => Some(Self::Cylinder),
            1 => Some(Self::Box),
            2 => Some(Self::Mesh),
            3 => Some(Self::AlignedMesh),
            _ => None,
        }
    }

    /// The catalogue's name of the kind (`cylinder`, `box`, `mesh`, `aligned_mesh`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Cylinder => "cylinder",
            Self::Box => "box",
            Self::Mesh => "mesh",
            Self::AlignedMesh => "aligned_mesh",
        }
    }

    /// The mesh file (inside `ycb/<name>/`) used for simulation, if any.
    pub fn mesh_file(self) -> Option<&'static str> {
        match self {
            Self::Mesh => Some("textured_meshlab_quart.obj"),
            Self::AlignedMesh => Some("mesh_aligned.obj"),
            _ => None,
        }
    }
}

/// One catalogue object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectInfo {
    /// Object id: 1-based DexYCB id, or 101.. for demo objects.
    pub id: u32,
    /// YCB name, also the mesh folder name (e.g. `005_tomato_soup_can`).
    pub name: String,
    /// Mass (kg).
    pub mass: f64,
    /// Collision geometry kind.
    pub collision: CollisionKind,
    /// Primitive dimensions (m): cylinder (radius, height, 0), box (x, y, z size).
    pub dims: [f64; 3],
    /// World-frame offset (m) added to synthesised labels' positions.
    #[serde(default)]
    pub synth_offset: [f64; 3],
    /// An explicit mesh file for mesh kinds (user objects); `None` means
    /// `<data>/ycb/<name>/<file chosen by kind>`.
    #[serde(default)]
    pub mesh: Option<std::path::PathBuf>,
}

const DEXYCB_CSV: &str = include_str!("../../assets/objects/dexycb_objects.csv");
const DEMO_CSV: &str = include_str!("../../assets/objects/demo_objects.csv");

/// The 21 DexYCB objects, by id order.
pub fn dexycb_catalogue() -> Vec<ObjectInfo> {
    parse_catalogue(DEXYCB_CSV)
}

/// The project's demo objects (primitives), by id order.
pub fn demo_catalogue() -> Vec<ObjectInfo> {
    parse_catalogue(DEMO_CSV)
}

fn parse_catalogue(csv: &str) -> Vec<ObjectInfo> {
    let mut out = Vec::new();
    for line in csv.lines() {
        if line.starts_with('#') || line.starts_with("id,") || line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| f[i].parse::<f64>().expect("catalogue numbers are valid");
        let collision = match f[3] {
            "cylinder" => CollisionKind::Cylinder,
            "box" => CollisionKind::Box,
            "mesh" => CollisionKind::Mesh,
            "aligned_mesh" => CollisionKind::AlignedMesh,
            other => panic!("catalogue: unknown collision kind {other}"),
        };
        out.push(ObjectInfo {
            id: f[0].parse().expect("catalogue id"),
            name: f[1].to_string(),
            mass: num(2),
            collision,
            dims: [num(4), num(5), num(6)],
            synth_offset: [num(7), num(8), num(9)],
            mesh: None,
        });
    }
    out
}

/// The lightest object mass accepted (kg): below it an object barely feels gravity, and a
/// stability test of it means nothing.
pub const MIN_OBJECT_MASS_KG: f64 = 1e-3;
/// The heaviest object mass accepted (kg).
pub const MAX_OBJECT_MASS_KG: f64 = 100.0;

/// The objects labels may refer to: the built-in DexYCB and demo objects plus any user objects
/// (arbitrary OBJ meshes or primitives) read from a JSON file.
#[derive(Clone, Debug, PartialEq)]
pub struct Catalogue {
    /// Every object, unique ids.
    pub objects: Vec<ObjectInfo>,
}

/// The JSON shape of a user object file: `{"objects": [ObjectInfo, ...]}`.
#[derive(Deserialize)]
struct UserObjects {
    objects: Vec<ObjectInfo>,
}

impl Catalogue {
    /// The 21 DexYCB objects and the demo primitives.
    pub fn builtin() -> Self {
        Self {
            objects: dexycb_catalogue()
                .into_iter()
                .chain(demo_catalogue())
                .collect(),
        }
    }

    /// Adds the objects of a user file, e.g.
    /// `{"objects": [{"id": 201, "name": "my_mug", "mass": 0.2, "collision": "mesh",
    /// "dims": [0, 0, 0], "mesh": "mug.obj"}]}`; a relative `mesh` path is taken from the file's
    /// folder. Errors name the file and the object.
    pub fn with_user_file(mut self, path: &std::path::Path) -> anyhow::Result<Self> {
        let text = crate::io::input::read_input_text(path, crate::io::input::MAX_TEXT_BYTES)
            .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
        let user: UserObjects = serde_json::from_str(&text).map_err(|e| {
            anyhow::anyhow!(
                "{}: expected {{\"objects\": [{{id, name, mass, collision, dims, mesh?}}]}}: {e}",
                path.display()
            )
        })?;
        let dir = path.parent().unwrap_or(std::path::Path::new("."));
        for mut o in user.objects {
            if self.get(o.id).is_some() {
                anyhow::bail!(
                    "{}: object {}: id {} is already taken",
                    path.display(),
                    o.name,
                    o.id
                );
            }
            // The name becomes a directory of a zoo (`<id>_<name>/`).
            crate::io::path::path_component(&o.name, "object name")
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            if !(MIN_OBJECT_MASS_KG..=MAX_OBJECT_MASS_KG).contains(&o.mass) {
                anyhow::bail!(
                    "{}: object {}: mass {} kg, expected {MIN_OBJECT_MASS_KG} to \
                     {MAX_OBJECT_MASS_KG} kg (what a hand can lift)",
                    path.display(),
                    o.name,
                    o.mass
                );
            }
            if let Some(k) = o.dims.iter().position(|d| !d.is_finite() || *d < 0.0) {
                anyhow::bail!(
                    "{}: object {}: dims[{k}] = {} m, expected a finite size ≥ 0",
                    path.display(),
                    o.name,
                    o.dims[k]
                );
            }
            let needs_mesh = matches!(
                o.collision,
                CollisionKind::Mesh | CollisionKind::AlignedMesh
            );
            match &o.mesh {
                Some(m) if m.is_relative() => o.mesh = Some(dir.join(m)),
                None if needs_mesh => anyhow::bail!(
                    "{}: object {}: collision '{}' needs a 'mesh' file",
                    path.display(),
                    o.name,
                    o.collision.name()
                ),
                _ => {}
            }
            self.objects.push(o);
        }
        Ok(self)
    }

    /// The object with this id.
    pub fn get(&self, id: u32) -> Option<&ObjectInfo> {
        self.objects.iter().find(|o| o.id == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_has_21_objects() {
        let c = dexycb_catalogue();
        assert_eq!(c.len(), 21);
        assert_eq!(c[3].name, "005_tomato_soup_can");
        assert_eq!(c[3].collision, CollisionKind::Cylinder);
        assert!((c[1].mass - 0.453).abs() < 1e-12);
    }
}
