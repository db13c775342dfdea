//! Reading a glTF file's bytes, below everything that interprets them: the
//! gltf crate's parse (its panics turned into this file's error), the
//! buffers (BIN chunk, data URIs, files beside a .gltf), and the import
//! error that names the file.

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum GltfImportError {
    #[error("{0}:0: cannot read: {1}")]
    Io(String, String),
    #[error("{0}:0: not a valid glTF file: {1}")]
    Malformed(String, String),
    #[error("{0}:0: {1}")]
    Unsupported(String, String),
}

/// The gltf crate's reading of a file's bytes. Its validation has panicked
/// on malformed indices (gltf-json 1.4.1, mesh.rs:151): its panics are this
/// file's error, ours after it stay visible to the fuzzer.
pub(super) fn parse_document(bytes: &[u8], p: &str) -> Result<gltf::Gltf, GltfImportError> {
    crate::catch_quietly(|| gltf::Gltf::from_slice(bytes))
        .unwrap_or_else(|panic| Err(gltf::Error::Io(std::io::Error::other(format!("the glTF reader failed: {}", crate::panic_message(panic.as_ref()))))))
        .map_err(|e| GltfImportError::Malformed(p.to_string(), e.to_string()))
}

/// Every buffer of `g`: the BIN chunk, data URIs, or files beside the
/// `.gltf` (`beside`: its folder). Errors name the file `p`.
pub(super) fn read_buffers(g: &gltf::Gltf, p: &str, beside: Option<&Path>) -> Result<Vec<Vec<u8>>, GltfImportError> {
    use base64::Engine as _;
    let p = p.to_string();
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for b in g.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => g.blob.clone().ok_or_else(|| GltfImportError::Malformed(p.clone(), "missing BIN chunk".into()))?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                let b64 = uri.split_once(',').map(|x| x.1).unwrap_or("");
                base64::engine::general_purpose::STANDARD.decode(b64).map_err(|e| GltfImportError::Malformed(p.clone(), format!("buffer data URI: {e}")))?
            }
            gltf::buffer::Source::Uri(uri) => {
                let Some(dir) = beside else {
                    return Err(GltfImportError::Unsupported(p.clone(), format!("buffer {} is in another file ('{uri}')", b.index())));
                };
                let f = dir.join(uri);
                std::fs::read(&f).map_err(|e| GltfImportError::Io(f.display().to_string(), e.to_string()))?
            }
        };
        if data.len() < b.length() {
            return Err(GltfImportError::Malformed(p.clone(), format!("buffer {} holds {} bytes, needs {}", b.index(), data.len(), b.length())));
        }
        buffers.push(data);
    }
    Ok(buffers)
}
