//! An episode scene as an animated glTF 2.0 binary (`.glb`): one node per part with its mesh
//! (flat-shaded, non-indexed triangles) and colour, and one animation with a translation and a
//! rotation channel per moving part, sampled at the control steps (linear interpolation).
//!
//! Hand-written on purpose: `gltf-json` would only type the few JSON entries built here with
//! serde_json, while the GLB container and the packed buffers are ours either way.

use crate::view::scene::EpisodeScene;
use serde_json::{json, Value};

/// Binary buffer and the JSON entries that point into it.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    /// Appends `data` (f32 components, `kind` VEC3/VEC4/SCALAR) and returns its accessor index;
    /// `vertex` marks vertex attributes (buffer view target ARRAY_BUFFER), `bounds` writes
    /// min/max.
    fn accessor(
        &mut self,
        data: &[f32],
        kind: &str,
        components: usize,
        bounds: bool,
        vertex: bool,
    ) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        for v in data {
            self.bin.extend(v.to_le_bytes());
        }
        let mut view = json!({
            "buffer": 0,
            "byteOffset": offset,
            "byteLength": data.len() * 4,
        });
        if vertex {
            view["target"] = json!(34962);
        }
        self.views.push(view);
        let mut a = json!({
            "bufferView": self.views.len() - 1,
            "componentType": 5126,
            "count": data.len() / components,
            "type": kind,
        });
        if bounds {
            let mut lo = vec![f32::INFINITY; components];
            let mut hi = vec![f32::NEG_INFINITY; components];
            for c in data.chunks(components) {
                for k in 0..components {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }
}

/// sRGB byte to linear colour component (glTF colour factors are linear).
fn linear(c: u8) -> f64 {
    let s = c as f64 / 255.0;
    if s <= 0.04045 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// The `.glb` bytes of `scene`.
pub fn episode_glb(scene: &EpisodeScene) -> Vec<u8> {
    let mut b = Builder::default();
    let mut materials: Vec<[u8; 3]> = Vec::new();
    let mut meshes = Vec::new();
    let mut nodes = Vec::new();
    let times: Vec<f32> = (0..scene.frames)
        .map(|f| (f as f64 * scene.control_dt) as f32)
        .collect();
    let time_acc = b.accessor(&times, "SCALAR", 1, true, false);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for (i, part) in scene.parts.iter().enumerate() {
        let m = materials
            .iter()
            .position(|c| *c == part.color)
            .unwrap_or_else(|| {
                materials.push(part.color);
                materials.len() - 1
            });
        let pos: Vec<f32> = part.mesh.positions.iter().flatten().copied().collect();
        let nor: Vec<f32> = part.mesh.normals.iter().flatten().copied().collect();
        let pa = b.accessor(&pos, "VEC3", 3, true, true);
        let na = b.accessor(&nor, "VEC3", 3, false, true);
        meshes.push(json!({
            "name": part.name,
            "primitives": [{"attributes": {"POSITION": pa, "NORMAL": na}, "material": m}],
        }));
        let p0 = part.pose(0);
        let t = p0.translation.vector;
        let q = p0.rotation;
        nodes.push(json!({
            "name": part.name,
            "mesh": i,
            "translation": [t.x, t.y, t.z],
            "rotation": [q.i, q.j, q.k, q.w],
        }));
        if part.poses.len() > 1 {
            let tr: Vec<f32> = (0..scene.frames)
                .flat_map(|f| {
                    let v = part.pose(f).translation.vector;
                    [v.x as f32, v.y as f32, v.z as f32]
                })
                .collect();
            let mut prev: Option<nalgebra::UnitQuaternion<f64>> = None;
            let ro: Vec<f32> = (0..scene.frames)
                .flat_map(|f| {
                    let mut q = part.pose(f).rotation;
                    // Keep consecutive quaternions in one hemisphere for interpolation.
                    if prev.is_some_and(|p| p.coords.dot(&q.coords) < 0.0) {
                        q = nalgebra::UnitQuaternion::new_unchecked(-q.into_inner());
                    }
                    prev = Some(q);
                    [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
                })
                .collect();
            let ta = b.accessor(&tr, "VEC3", 3, false, false);
            let ra = b.accessor(&ro, "VEC4", 4, false, false);
            for (acc, path) in [(ta, "translation"), (ra, "rotation")] {
                samplers.push(json!({"input": time_acc, "output": acc, "interpolation": "LINEAR"}));
                channels.push(json!({
                    "sampler": samplers.len() - 1,
                    "target": {"node": i, "path": path},
                }));
            }
        }
    }
    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    let doc = json!({
        "asset": {"version": "2.0", "generator": "dgrasp export-gltf"},
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials.iter().map(|c| json!({
            "pbrMetallicRoughness": {
                "baseColorFactor": [linear(c[0]), linear(c[1]), linear(c[2]), 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 0.8,
            }
        })).collect::<Vec<_>>(),
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": b.bin.len()}],
        "animations": [{"name": "episode", "samplers": samplers, "channels": channels}],
    });
    let mut text = serde_json::to_vec(&doc).expect("JSON of plain values");
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let total = 12 + 8 + text.len() + 8 + b.bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((text.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(text);
    out.extend((b.bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(b.bin);
    out
}
