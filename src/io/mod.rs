//! File formats that know nothing of hands or grasps: numeric arrays ([`array`]), npz archives
//! and joblib-pickled array dicts ([`array_file`]), and the safe pickle reader ([`pickle`]) that
//! both the label loader and the PyTorch policy importer use; JSON helpers ([`json`]:
//! fingerprints, NaN as `null`, where two documents differ); f32 vectors packed into JSON as
//! base64 ([`packed_f32`]); atomic writes ([`write_atomic`]); names checked to be one path
//! component ([`path::path_component`]); input files read whole only when regular and bounded
//! ([`input`]).

pub mod array;
pub mod array_file;
pub mod atomic;
pub mod input;
pub mod json;
pub mod packed_f32;
pub mod path;
pub mod pickle;

pub use array::Array;
pub use array_file::{ArrayError, ArrayFile};
pub use atomic::write_atomic;
