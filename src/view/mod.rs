//! Seeing episodes and runs without a display: triangle scenes of recorded episodes, a software
//! rasteriser with a PNG encoder, an animated glTF (.glb) writer and training-curve plots.

pub mod font;
pub mod gltf;
pub mod mesh;
pub mod plot;
pub mod png;
pub mod raster;
pub mod render;
pub mod scene;
