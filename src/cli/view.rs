//! `dgrasp render`, `dgrasp export-gltf` and `dgrasp plot`: pictures of recorded episodes and of
//! training runs, without a display.

use crate::data::episode::EpisodeRecord;
use crate::data::objects::Catalogue;
use crate::sim::hand_model::HandModel;
use crate::view::plot::{chart_grid, Line, Series};
use crate::view::raster::Camera;
use crate::view::render::{contact_sheet, key_frames, render_frame};
use crate::view::scene::EpisodeScene;
use std::path::{Path, PathBuf};

/// Where an episode comes from: a recorded `episode_NNNN.npz`, or a record directory (its
/// first episode, or `--label`'s).
#[derive(clap::Args, Debug)]
pub struct EpisodeSource {
    /// An episode file or a directory written by `eval --record` / `rollout --record`.
    input: PathBuf,
    /// In a directory: the episode of this label index (0-based; default: the first one).
    #[arg(long)]
    label: Option<usize>,
    /// Reference data directory (object meshes; default DGRASP_DATA or ../shared/data).
    #[arg(long)]
    data: Option<PathBuf>,
}

impl EpisodeSource {
    fn load(&self) -> anyhow::Result<(PathBuf, EpisodeScene)> {
        let file = if self.input.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(&self.input)
                .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", self.input.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    let n = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                    n.starts_with("episode_") && n.ends_with(".npz") && !n.contains(".graspxl")
                })
                .collect();
            files.sort();
            match self.label {
                Some(l) => self.input.join(format!("episode_{l:04}.npz")),
                None => files.into_iter().next().ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}: no episode_NNNN.npz in it (record one with `dgrasp rollout --record DIR`)",
                        self.input.display()
                    )
                })?,
            }
        } else {
            self.input.clone()
        };
        let record = EpisodeRecord::read(&file)?;
        let data = self.data.clone().or_else(crate::data::default_data_dir);
        let scene = EpisodeScene::build(
            &record,
            &HandModel::builtin_mano(),
            &Catalogue::builtin(),
            data.as_deref(),
        )
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
        Ok((file, scene))
    }
}

/// Arguments of `dgrasp render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    source: EpisodeSource,
    /// Output directory for the PNG frames and the contact sheet.
    #[arg(long)]
    out: PathBuf,
    /// Render every N-th frame as its own PNG (0 to 100,000; 0: only the contact sheet).
    #[arg(long, default_value_t = 15, value_parser = crate::cli::count_in(0, 100000))]
    every: usize,
    /// Frames on the contact sheet (1 to 64).
    #[arg(long, default_value_t = 6, value_parser = crate::cli::count_in(1, 64))]
    sheet_frames: usize,
    /// Frame width (pixels, 16 to 8,192).
    #[arg(long, default_value_t = 480, value_parser = crate::cli::count_in(16, 8192))]
    width: usize,
    /// Frame height (pixels, 16 to 8,192).
    #[arg(long, default_value_t = 360, value_parser = crate::cli::count_in(16, 8192))]
    height: usize,
    /// Camera distance from the object's mean position (m, above 0 and at most 100).
    #[arg(long, default_value_t = 0.55)]
    distance: f64,
    /// Camera azimuth about world z, from +x (degrees; any finite angle).
    #[arg(long, default_value_t = -60.0)]
    azimuth_deg: f64,
    /// Camera elevation above the horizontal (degrees; any finite angle).
    #[arg(long, default_value_t = 30.0)]
    elevation_deg: f64,
}

/// Runs `dgrasp render`.
pub fn render(a: RenderArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.distance > 0.0 && a.distance <= 100.0,
        "--distance: expected a positive distance up to 100 m, got {}",
        a.distance
    );
    for (flag, v) in [
        ("--azimuth-deg", a.azimuth_deg),
        ("--elevation-deg", a.elevation_deg),
    ] {
        anyhow::ensure!(v.is_finite(), "{flag}: expected a finite angle, got {v}");
    }
    let (file, scene) = a.source.load()?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", a.out.display()))?;
    let camera = Camera::orbit(
        scene.focus(),
        a.distance,
        a.azimuth_deg.to_radians(),
        a.elevation_deg.to_radians(),
    );
    let mut written = 0;
    if a.every > 0 {
        for f in (0..scene.frames).step_by(a.every) {
            render_frame(&scene, f, &camera, a.width, a.height)
                .write_png(&a.out.join(format!("frame_{f:04}.png")))?;
            written += 1;
        }
    }
    let frames = key_frames(scene.frames, a.sheet_frames);
    let sheet = contact_sheet(&scene, &frames, &camera, a.width / 2, a.height / 2, 3);
    let sheet_path = a.out.join("contact_sheet.png");
    sheet.write_png(&sheet_path)?;
    eprintln!(
        "rendered {} ({} frames): {written} frame PNGs and {} in {}",
        file.display(),
        scene.frames,
        sheet_path.display(),
        a.out.display()
    );
    Ok(())
}

/// Arguments of `dgrasp export-gltf`.
#[derive(clap::Args, Debug)]
pub struct ExportGltfArgs {
    #[command(flatten)]
    source: EpisodeSource,
    /// Output `.glb` file.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `dgrasp export-gltf`.
pub fn export_gltf(a: ExportGltfArgs) -> anyhow::Result<()> {
    let (file, scene) = a.source.load()?;
    let glb = crate::view::gltf::episode_glb(&scene);
    crate::io::write_atomic(&a.out, &glb)?;
    eprintln!(
        "wrote {} ({} parts, {} frames, {} bytes) from {}",
        a.out.display(),
        scene.parts.len(),
        scene.frames,
        glb.len(),
        file.display()
    );
    Ok(())
}

/// Arguments of `dgrasp plot`.
#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// Run directories of `train-grasp` (their `metrics.csv`), or learning curves of
    /// `benches/learn_curve.sh` (`curve.csv`); several are drawn into the same charts, one
    /// colour each, labelled by their directory name.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Output PNG (default: the first run's directory, `curves.png`).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// The learning-curve charts (`curve.csv` columns): title, x column, y column.
const CURVE_CHARTS: &[(&str, &str, &str)] = &[
    (
        "train success / training min",
        "train_minutes",
        "train_success",
    ),
    (
        "test success / training min",
        "train_minutes",
        "test_success",
    ),
    ("train success / env steps", "env_steps", "train_success"),
    ("test success / env steps", "env_steps", "test_success"),
];

/// The columns plotted, in order, with their titles.
const PLOTTED: &[(&str, &str)] = &[
    ("mean_reward", "reward per step"),
    ("position", "position term"),
    ("pose", "pose term"),
    ("contact", "contact term"),
    ("impulse", "impulse term"),
    ("object_velocity", "object velocity term"),
    ("wrist_linear_velocity", "wrist lin vel term"),
    ("wrist_angular_velocity", "wrist ang vel term"),
    ("contact_ratio_end_of_grasp", "contact ratio step 60"),
    ("test_success", "test success"),
    ("learning_rate", "learning rate"),
    ("mean_std", "action std"),
];

/// Reads `metrics.csv` into named columns.
pub fn read_metrics(path: &Path) -> anyhow::Result<Vec<(String, Vec<f64>)>> {
    let text = crate::io::input::read_input_text(path, crate::io::input::MAX_TEXT_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| anyhow::anyhow!("{}: empty, expected a header line", path.display()))?
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (n, l) in lines.enumerate() {
        let vals: Vec<&str> = l.split(',').collect();
        anyhow::ensure!(
            vals.len() == header.len(),
            "{}: line {}: {} fields, expected {}",
            path.display(),
            n + 2,
            vals.len(),
            header.len()
        );
        for (c, v) in cols.iter_mut().zip(vals) {
            c.push(v.parse().unwrap_or(f64::NAN));
        }
    }
    Ok(header.into_iter().zip(cols).collect())
}

/// Runs `dgrasp plot`.
pub fn plot(a: PlotArgs) -> anyhow::Result<()> {
    let curves = a.runs.iter().all(|p| p.is_file());
    anyhow::ensure!(
        curves || a.runs.iter().all(|p| p.is_dir()),
        "plot: give run directories or curve.csv files, not a mix (or a path that does not exist)"
    );
    // (label, columns) per input.
    let mut inputs = Vec::new();
    for p in &a.runs {
        let file = if curves {
            p.clone()
        } else {
            p.join("metrics.csv")
        };
        let dir = if curves {
            p.parent()
        } else {
            Some(p.as_path())
        };
        let label = dir.and_then(|d| d.file_name()).map_or_else(
            || p.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let mut cols = read_metrics(&file)?;
        let need = if curves { "train_seconds" } else { "iteration" };
        let Some(x) = cols.iter().find(|c| c.0 == need).map(|c| c.1.clone()) else {
            anyhow::bail!("{}: no `{need}` column", file.display());
        };
        if curves {
            cols.push(("train_minutes".into(), x.iter().map(|s| s / 60.0).collect()));
        }
        inputs.push((label, cols));
    }
    let labelled = inputs.len() > 1;
    let charts: Vec<(String, &str, &str)> = if curves {
        CURVE_CHARTS
            .iter()
            .map(|(t, x, y)| (t.to_string(), *x, *y))
            .collect()
    } else {
        PLOTTED
            .iter()
            .map(|(name, title)| (title.to_string(), "iteration", *name))
            .collect()
    };
    let series: Vec<Series> = charts
        .into_iter()
        .filter_map(|(title, x, y)| {
            let lines: Vec<Line> = inputs
                .iter()
                .filter_map(|(label, cols)| {
                    let col = |name: &str| cols.iter().find(|c| c.0 == name).map(|c| &c.1);
                    let (xs, ys) = (col(x)?, col(y)?);
                    Some(Line {
                        label: if labelled {
                            label.clone()
                        } else {
                            String::new()
                        },
                        points: xs.iter().copied().zip(ys.iter().copied()).collect(),
                    })
                })
                .collect();
            (!lines.is_empty()).then_some(Series { title, lines })
        })
        .collect();
    let first = &a.runs[0];
    let out = a.out.unwrap_or_else(|| {
        if curves {
            first.with_file_name("curves.png")
        } else {
            first.join("curves.png")
        }
    });
    let columns = if curves { 2 } else { 3 };
    chart_grid(&series, columns, 360, 220).write_png(&out)?;
    eprintln!(
        "wrote {} ({} charts, {} runs)",
        out.display(),
        series.len(),
        inputs.len()
    );
    Ok(())
}
