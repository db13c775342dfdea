//! `nemf render`: frames of a motion to PNG, offscreen, with the studio's renderer.

use anyhow::{Context as _, Result, bail};
use serde::Serialize;

use super::args::RenderArgs;
use super::{say, say_json};
use nemf::motion::Motion;
use nemf::motion::mesh::SkinnedMesh;
use nemf::render::figure::Show;
use nemf::render::sheet::{self, Offscreen, Posed};

/// The `--json` line of `nemf render`.
#[derive(Serialize)]
struct RenderJson<'a> {
    out: &'a std::path::Path,
    width: u32,
    height: u32,
    adapter: &'a str,
    setup_ms: f64,
    render_ms: f64,
}

/// The motion to draw and the file's own mesh (FBX, glTF), read together.
fn load_frames(path: &std::path::Path, gltf_fps: Option<f32>) -> Result<(Motion, Option<SkinnedMesh>)> {
    let (m, mesh) = nemf::io::load_animation_with_mesh(path, gltf_fps, &super::animation())?;
    if m.frames() == 0 {
        bail!("{}:0: the motion has no frames", path.display());
    }
    Ok((m, mesh))
}

/// Image size from `--width` / `--height` (16:9 when one is given; tiles
/// of a sheet are square by default).
fn image_size(r: &RenderArgs) -> (u32, u32) {
    match (r.width, r.height, r.sheet) {
        (Some(w), Some(h), _) => (w, h),
        (Some(w), None, _) => (w, (w * 9 / 16).max(1)),
        (None, Some(h), _) => ((h * 16 / 9).max(1), h),
        (None, None, true) => (320, 320),
        (None, None, false) => (1280, 720),
    }
}

pub fn render(r: RenderArgs) -> Result<()> {
    let (main, main_mesh) = load_frames(&r.input, None)?;
    let (compare, compare_mesh) = match &r.compare {
        Some(p) => {
            let (m, mesh) = load_frames(p, Some(main.fps))?;
            (Some(m), mesh)
        }
        None => (None, None),
    };
    if r.sheet && r.onion {
        bail!("--sheet and --onion: choose one");
    }
    if r.every == 0 {
        bail!("--every: must be at least 1");
    }
    if !(r.sheet || r.onion) && r.frame >= main.frames() {
        bail!("--frame: {} is outside the clip (0..{})", r.frame, main.frames() - 1);
    }
    let (w, h) = image_size(&r);
    let t0 = std::time::Instant::now();
    let mut off = Offscreen::new()?;
    let setup_ms = t0.elapsed().as_secs_f64() * 1e3;
    // The file's own mesh when it has one (FBX), else a body from the bones.
    let body_of = |mesh: Option<SkinnedMesh>, m: &Motion| {
        std::sync::Arc::new(mesh.filter(|b| b.inverse_bind.len() == m.joints()).unwrap_or_else(|| nemf::motion::mesh::mannequin(m)))
    };
    let mut posed = Posed::new(&main);
    let mut posed_cmp = compare.as_ref().map(Posed::new);
    if !r.bones {
        posed = posed.with_body(body_of(main_mesh, &main), Show::Mesh);
        if let (Some(p), Some(c)) = (posed_cmp.take(), compare.as_ref()) {
            posed_cmp = Some(p.with_body(body_of(compare_mesh, c), Show::Mesh));
        }
    }
    let frames: Vec<usize> = (0..main.frames()).step_by(r.every).collect();
    let t1 = std::time::Instant::now();
    let img = if r.sheet {
        sheet::contact_sheet(&mut off, &posed, posed_cmp.as_ref(), &frames, (w, h), r.columns)?
    } else if r.onion {
        off.render(&sheet::onion_scene(&posed, posed_cmp.as_ref(), &frames, w as f32 / h as f32), w, h)?
    } else {
        off.render(&sheet::frame_scene(&posed, posed_cmp.as_ref(), r.frame, w as f32 / h as f32), w, h)?
    };
    let render_ms = t1.elapsed().as_secs_f64() * 1e3;
    let png = sheet::encode_png(&img)?;
    nemf::atomic_file::write(&r.out, &png).with_context(|| format!("{}:0: cannot write", r.out.display()))?;
    if r.json {
        return say_json(&RenderJson { out: &r.out, width: img.width(), height: img.height(), adapter: &off.gpu.adapter, setup_ms, render_ms });
    }
    say(format_args!(
        "wrote {} ({}×{}) on {} in {render_ms:.0} ms (+{setup_ms:.0} ms device setup)",
        r.out.display(),
        img.width(),
        img.height(),
        off.gpu.adapter
    ))
}
