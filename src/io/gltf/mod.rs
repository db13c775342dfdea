//! glTF 2.0: binary export of a clip (skeleton, skin, the character's mesh
//! or a box per bone, one animation), export back onto the user's own
//! character file, and import of a skinned file into a clip and its mesh.

mod animations;
mod document;
mod export;
mod import;
mod onto;
mod skin;

pub use animations::animations;
pub use document::GltfImportError;
pub use export::{GltfError, save_glb, save_glb_with, to_glb, to_glb_with};
pub use import::{DEFAULT_FPS, KeyRate, MAX_SAMPLES, load, load_animation, load_with_rate, parse_with_rate};
pub use onto::{OntoError, reanimated_glb, save_onto};
pub use skin::load_mesh;
