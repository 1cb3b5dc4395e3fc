//! Rendering an episode scene to pictures: single frames and a contact sheet of key frames.

use crate::view::font::draw_text;
use crate::view::png::Image;
use crate::view::raster::{Camera, Canvas};
use crate::view::scene::EpisodeScene;

/// Background colour of rendered frames.
pub const BACKGROUND: [u8; 3] = [236, 240, 244];

/// Frame `f` of `scene` seen through `camera`, `width` × `height` pixels, with a caption (step,
/// time, phase).
pub fn render_frame(
    scene: &EpisodeScene,
    f: usize,
    camera: &Camera,
    width: usize,
    height: usize,
) -> Image {
    let mut c = Canvas::new(width, height, BACKGROUND, camera);
    for (i, part) in scene.parts.iter().enumerate() {
        let pose = part.pose(f);
        let color = scene.color(i, f);
        for t in part.mesh.positions.chunks(3) {
            let p = |k: usize| {
                pose * nalgebra::Point3::new(t[k][0] as f64, t[k][1] as f64, t[k][2] as f64)
            };
            c.triangle(p(0), p(1), p(2), color);
        }
    }
    let phase = match scene.phase.get(f).map(|p| p.round() as i64) {
        Some(1) => "test",
        Some(2) => "motion",
        _ => "grasp",
    };
    let caption = format!("step {f} t {:.2}s {phase}", f as f64 * scene.control_dt);
    let scale = (width / 200).max(1);
    draw_text(&mut c.image, 4, 4, &caption, scale, [20, 20, 20]);
    c.image
}

/// `count` frames evenly spaced from the first to the last, as indices.
pub fn key_frames(frames: usize, count: usize) -> Vec<usize> {
    if frames == 0 || count == 0 {
        return Vec::new();
    }
    if count == 1 || frames == 1 {
        return vec![frames - 1];
    }
    (0..count).map(|k| k * (frames - 1) / (count - 1)).collect()
}

/// The key frames of `scene` tiled `columns` wide, each `tile_w` × `tile_h`.
pub fn contact_sheet(
    scene: &EpisodeScene,
    frames: &[usize],
    camera: &Camera,
    tile_w: usize,
    tile_h: usize,
    columns: usize,
) -> Image {
    let columns = columns.max(1);
    let rows = frames.len().div_ceil(columns);
    let mut sheet = Image::new(columns * tile_w, rows.max(1) * tile_h, [255; 3]);
    for (k, &f) in frames.iter().enumerate() {
        let tile = render_frame(scene, f, camera, tile_w, tile_h);
        sheet.blit(&tile, (k % columns) * tile_w, (k / columns) * tile_h);
    }
    sheet
}

/// The contact sheet of a recorded episode as the README shows the demo grasp: six key frames,
/// 240 × 180 pixels each, three per row, the camera 0.45 m from the object's mean position at
/// azimuth 120° and elevation 25°; object meshes from `data_dir` where needed.
pub fn episode_contact_sheet(
    record: &crate::data::episode::EpisodeRecord,
    data_dir: Option<&std::path::Path>,
) -> anyhow::Result<Image> {
    let scene = EpisodeScene::build(
        record,
        &crate::sim::hand_model::HandModel::builtin_mano(),
        &crate::data::objects::Catalogue::builtin(),
        data_dir,
    )?;
    let camera = Camera::orbit(scene.focus(), 0.45, 120f64.to_radians(), 25f64.to_radians());
    let frames = key_frames(scene.frames, 6);
    Ok(contact_sheet(&scene, &frames, &camera, 240, 180, 3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_frames_span_the_episode() {
        assert_eq!(key_frames(195, 4), vec![0, 64, 129, 194]);
        assert_eq!(key_frames(1, 6), vec![0]);
        assert!(key_frames(0, 3).is_empty());
    }
}
