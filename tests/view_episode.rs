//! End to end through the command line: `rollout --record` a demo episode, then `render` it to
//! PNG and `export-gltf` it, and check what came out (the pictures show the hand, the object
//! and the table; the .glb is structurally valid and animates every recorded step).

use dgrasp::data::episode::EpisodeRecord;
use dgrasp::view::scene::{HAND_COLOR, OBJECT_COLOR, TABLE_COLOR};
use std::path::Path;

mod cli_run;
use cli_run::dgrasp_ok as dgrasp;

/// Decodes the RGB pixels of a PNG written by the project.
fn decode_png(bytes: &[u8]) -> (usize, usize, Vec<[u8; 3]>) {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let px = buf[..info.buffer_size()]
        .chunks(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width as usize, info.height as usize, px)
}

/// Pixels that are `base` shaded by some factor (hue match within a few levels).
fn shaded_count(px: &[[u8; 3]], base: [u8; 3]) -> usize {
    px.iter()
        .filter(|p| {
            let s = p[0] as f64 / base[0] as f64;
            s > 0.3 && (0..3).all(|k| (p[k] as f64 - base[k] as f64 * s).abs() <= 3.0)
        })
        .count()
}

#[test]
fn a_recorded_demo_episode_renders_and_exports() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let rec_s = rec.to_str().unwrap();
    dgrasp(["rollout", "--label", "2", "--record", rec_s]);
    let episode = rec.join("episode_0002.npz");
    let record = EpisodeRecord::read(&episode).unwrap();
    assert_eq!(record.label, 2);
    assert_eq!(
        record.len(),
        196,
        "initial state + 60 grasp + 135 test steps"
    );

    let png_dir = dir.path().join("png");
    dgrasp([
        "render",
        rec_s,
        "--out",
        png_dir.to_str().unwrap(),
        "--every",
        "100",
    ]);
    let (w, h, px) = decode_png(&std::fs::read(png_dir.join("frame_0000.png")).unwrap());
    assert_eq!((w, h), (480, 360));
    for (what, color, least) in [
        ("hand", HAND_COLOR, 500),
        ("object", OBJECT_COLOR, 500),
        ("table", TABLE_COLOR, 5000),
    ] {
        let n = shaded_count(&px, color);
        assert!(
            n >= least,
            "the {what} covers only {n} pixels of the first frame"
        );
    }
    assert!(png_dir.join("frame_0100.png").exists());
    assert!(png_dir.join("contact_sheet.png").exists());

    let glb = dir.path().join("episode.glb");
    dgrasp([
        "export-gltf",
        episode.to_str().unwrap(),
        "--out",
        glb.to_str().unwrap(),
    ]);
    check_glb(&glb, record.len());
}

/// Structural validation of a .glb: header, chunks, accessors inside their views and the
/// buffer, animation samplers over `frames` key frames targeting existing nodes.
fn check_glb(path: &Path, frames: usize) {
    let b = std::fs::read(path).unwrap();
    let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().unwrap()) as usize;
    assert_eq!(&b[0..4], b"glTF");
    assert_eq!(u32_at(4), 2);
    assert_eq!(u32_at(8), b.len());
    let json_len = u32_at(12);
    assert_eq!(&b[16..20], b"JSON");
    assert!(json_len.is_multiple_of(4));
    let doc: serde_json::Value = serde_json::from_slice(&b[20..20 + json_len]).unwrap();
    let bin_at = 20 + json_len;
    let bin_len = u32_at(bin_at);
    assert_eq!(&b[bin_at + 4..bin_at + 8], b"BIN\0");
    assert_eq!(bin_at + 8 + bin_len, b.len());
    assert_eq!(
        doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize,
        bin_len
    );
    assert_eq!(doc["asset"]["version"], "2.0");
    let views = doc["bufferViews"].as_array().unwrap();
    let accessors = doc["accessors"].as_array().unwrap();
    for a in accessors {
        let v = &views[a["bufferView"].as_u64().unwrap() as usize];
        let comps = match a["type"].as_str().unwrap() {
            "SCALAR" => 1,
            "VEC3" => 3,
            "VEC4" => 4,
            t => panic!("unexpected accessor type {t}"),
        };
        assert_eq!(a["componentType"], 5126);
        let len = v["byteLength"].as_u64().unwrap() as usize;
        let off = v["byteOffset"].as_u64().unwrap() as usize;
        assert_eq!(a["count"].as_u64().unwrap() as usize * comps * 4, len);
        assert!(off + len <= bin_len && off.is_multiple_of(4));
    }
    let nodes = doc["nodes"].as_array().unwrap();
    let meshes = doc["meshes"].as_array().unwrap();
    for n in nodes {
        assert!((n["mesh"].as_u64().unwrap() as usize) < meshes.len());
    }
    for m in meshes {
        let pos = &accessors[m["primitives"][0]["attributes"]["POSITION"]
            .as_u64()
            .unwrap() as usize];
        assert_eq!(pos["count"].as_u64().unwrap() % 3, 0, "whole triangles");
        assert!(pos["min"].is_array() && pos["max"].is_array());
    }
    let anim = &doc["animations"][0];
    let samplers = anim["samplers"].as_array().unwrap();
    assert!(!samplers.is_empty());
    for s in samplers {
        let input = &accessors[s["input"].as_u64().unwrap() as usize];
        assert_eq!(input["count"].as_u64().unwrap() as usize, frames);
        let output = &accessors[s["output"].as_u64().unwrap() as usize];
        assert_eq!(output["count"].as_u64().unwrap() as usize, frames);
    }
    for c in anim["channels"].as_array().unwrap() {
        assert!((c["target"]["node"].as_u64().unwrap() as usize) < nodes.len());
        assert!(["translation", "rotation"].contains(&c["target"]["path"].as_str().unwrap()));
    }
}

#[test]
fn absurd_image_sizes_and_sampling_steps_are_refused_before_any_work() {
    for (args, flag) in [
        (
            vec!["render", "x.npz", "--out", "/nonexistent/o", "--width", "0"],
            "--width",
        ),
        (
            vec![
                "render",
                "x.npz",
                "--out",
                "/nonexistent/o",
                "--width",
                "100000",
                "--height",
                "100000",
            ],
            "--width",
        ),
        (
            vec![
                "eval",
                "--policy",
                "gt-pd",
                "--penetration-resolution-mm",
                "0.001",
            ],
            "--penetration-resolution-mm",
        ),
    ] {
        let out = cli_run::dgrasp(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        // A size out of a flag's range is a usage error (2), a value checked later an error (1).
        assert!(matches!(out.status.code(), Some(1 | 2)), "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?}: {err}");
    }
}
