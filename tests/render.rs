//! Headless rendering: snapshot images of a fixed motion, what the pixels
//! say about the scene, and the `nemf render` CLI.
//!
//! Needs a graphics adapter; without a GPU, Mesa's lavapipe
//! (`apt-get install mesa-vulkan-drivers`) provides one. CI sets
//! NEMF_REQUIRE_GPU=1 so a missing adapter fails instead of skipping.
//! Update the stored images on purpose with
//! `NEMF_UPDATE_SNAPSHOTS=1 cargo test --release --test render`.

mod common;

use std::path::PathBuf;

use glam::Vec3;
use nemf::render::figure::FigureStyle;
use nemf::render::scene::Scene;
use nemf::render::sheet::{self, Offscreen, Posed};
use nemf::render::{OrbitCamera, figure};

fn offscreen() -> Option<Offscreen> {
    match Offscreen::new() {
        Ok(o) => Some(o),
        Err(e) if std::env::var_os("NEMF_REQUIRE_GPU").is_some() => panic!("NEMF_REQUIRE_GPU is set but: {e}"),
        Err(e) => {
            eprintln!("skipping: {e}");
            None
        }
    }
}

fn snapshot_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots").join(format!("{name}.png"))
}

/// Per-pixel tolerance: a channel may differ by 24/255 (rasteriser and MSAA
/// differences between drivers); at most 0.5% of pixels may exceed it.
fn check_snapshot(name: &str, img: &image::RgbaImage) {
    let path = snapshot_path(name);
    if std::env::var_os("NEMF_UPDATE_SNAPSHOTS").is_some() || !path.exists() && std::env::var_os("CI").is_none() {
        img.save(&path).expect("write snapshot");
        eprintln!("wrote {}", path.display());
        return;
    }
    let want = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8();
    assert_eq!(want.dimensions(), img.dimensions(), "{name}: size changed");
    let bad = want.pixels().zip(img.pixels()).filter(|(a, b)| a.0.iter().zip(b.0.iter()).any(|(x, y)| x.abs_diff(*y) > 24)).count();
    let frac = bad as f64 / (img.width() * img.height()) as f64;
    if frac > 0.005 {
        let out = std::env::temp_dir().join(format!("{name}.actual.png"));
        img.save(&out).ok();
        panic!(
            "{name}: {:.2}% of pixels differ from {} (actual image: {}); if the change is intended, run NEMF_UPDATE_SNAPSHOTS=1 cargo test --release --test render",
            frac * 100.0,
            path.display(),
            out.display()
        );
    }
}

#[test]
fn snapshots_of_a_fixed_walk_match() {
    let Some(mut off) = offscreen() else { return };
    let m = common::walk(60, 30.0);
    let posed = Posed::new(&m);
    for f in [0usize, 20] {
        let scene = sheet::frame_scene(&posed, None, f, 16.0 / 9.0);
        let img = off.render(&scene, 320, 180).expect("render");
        check_snapshot(&format!("walk_frame_{f}"), &img);
    }
    let frames: Vec<usize> = (0..60).step_by(15).collect();
    let scene = sheet::onion_scene(&posed, None, &frames, 2.0);
    check_snapshot("walk_onion", &off.render(&scene, 400, 200).expect("render"));
}

#[test]
fn pixels_show_the_figure_where_its_joints_project() {
    let Some(mut off) = offscreen() else { return };
    let m = common::walk(30, 30.0);
    let world = m.fk();
    let (w, h) = (400u32, 300u32);
    let mut cam = OrbitCamera::default();
    let (lo, hi) = figure::bounds(&world, [10]);
    cam.frame(lo, hi);
    let matrices = cam.matrices(w as f32 / h as f32);
    let mut scene = Scene::new(matrices);
    scene.background = [0.0, 0.0, 0.0, 1.0];
    let height = figure::character_height(&m);
    let selected = m.skeleton.joints.len() - 1;
    figure::add_frame(&mut scene, &m, &world, 10, height, &FigureStyle { selected: Some(selected), ..FigureStyle::default() });
    let img = off.render(&scene, w, h).expect("render");
    let px = |p: Vec3| {
        let q = matrices.view_proj.project_point3(p);
        let (x, y) = (((q.x * 0.5 + 0.5) * w as f32) as u32, ((0.5 - q.y * 0.5) * h as f32) as u32);
        *img.get_pixel(x.min(w - 1), y.min(h - 1))
    };
    // Every joint's centre is covered by its sphere: lit, not background.
    for (j, p) in world.frame_positions(10).iter().enumerate() {
        let c = px(*p);
        assert!(c.0[0] as u32 + c.0[1] as u32 + c.0[2] as u32 > 150, "joint {j} at {p} shows background {c:?}");
    }
    // The selected joint is drawn in the highlight colour (orange: red ≫ blue).
    let c = px(world.frame_positions(10)[selected]);
    assert!(c.0[0] as i32 - c.0[2] as i32 > 80, "selected joint not highlighted: {c:?}");
    // Far corners stay background.
    assert_eq!(img.get_pixel(0, 0).0, [0, 0, 0, 255]);
    // Nothing but the figure: most of the image is background.
    let lit = img.pixels().filter(|p| p.0[0] > 10 || p.0[1] > 10 || p.0[2] > 10).count();
    assert!(lit > 500 && (lit as f64) < 0.5 * (w * h) as f64, "lit pixels: {lit}");
}

/// The body skinned on the GPU stands where skinning on the CPU (the plain
/// reference) puts its vertices: every sampled vertex's pixel is lit.
#[test]
fn the_skinned_body_is_drawn_where_cpu_skinning_puts_it() {
    let Some(mut off) = offscreen() else { return };
    let m = common::walk(30, 30.0);
    let world = m.fk();
    let body = std::sync::Arc::new(nemf::motion::mesh::mannequin(&m));
    let (w, h) = (400u32, 300u32);
    let mut cam = OrbitCamera::default();
    let (lo, hi) = figure::bounds(&world, [12]);
    cam.frame(lo, hi);
    let matrices = cam.matrices(w as f32 / h as f32);
    let mut scene = Scene::new(matrices);
    scene.background = [0.0, 0.0, 0.0, 1.0];
    let height = figure::character_height(&m);
    figure::add_character(&mut scene, &m, &world, 12, height, &FigureStyle::default(), Some(&body), figure::Show::Mesh);
    assert_eq!(scene.bodies.len(), 1);
    let img = off.render(&scene, w, h).expect("render");
    let skinned = body.skin(&scene.bodies[0].skin);
    // Lit within a pixel of where the vertex projects (a silhouette vertex
    // sits on the body's edge).
    let lit = |p: Vec3| {
        let q = matrices.view_proj.project_point3(p);
        let (x, y) = (((q.x * 0.5 + 0.5) * w as f32) as i32, ((0.5 - q.y * 0.5) * h as f32) as i32);
        (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                let c = img.get_pixel((x + dx).clamp(0, w as i32 - 1) as u32, (y + dy).clamp(0, h as i32 - 1) as u32);
                c.0[0] as u32 + c.0[1] as u32 + c.0[2] as u32 > 60
            })
        })
    };
    let sample: Vec<Vec3> = skinned.iter().step_by(7).copied().collect();
    let covered = sample.iter().filter(|p| lit(**p)).count();
    assert!(covered as f64 >= 0.97 * sample.len() as f64, "{covered} of {} skinned vertices land on the drawn body", sample.len());
    // Bones alone draw much less of the image than the body.
    let mut bones = Scene::new(matrices);
    bones.background = [0.0, 0.0, 0.0, 1.0];
    figure::add_character(&mut bones, &m, &world, 12, height, &FigureStyle::default(), Some(&body), figure::Show::Bones);
    assert!(bones.bodies.is_empty());
    let count = |img: &image::RgbaImage| img.pixels().filter(|p| p.0[0] > 10 || p.0[1] > 10 || p.0[2] > 10).count();
    let (n_body, n_bones) = (count(&img), count(&off.render(&bones, w, h).expect("render")));
    assert!(n_body as f64 > 1.5 * n_bones as f64, "body {n_body} px, bones {n_bones} px");
    // Another frame moves the body.
    let mut later = Scene::new(matrices);
    later.background = [0.0, 0.0, 0.0, 1.0];
    figure::add_character(&mut later, &m, &world, 27, height, &FigureStyle::default(), Some(&body), figure::Show::Mesh);
    let img2 = off.render(&later, w, h).expect("render");
    let moved = img.pixels().zip(img2.pixels()).filter(|(a, b)| a.0.iter().zip(b.0.iter()).any(|(x, y)| x.abs_diff(*y) > 40)).count();
    assert!(moved > 300, "frames 12 and 27 differ in {moved} pixels");
}

#[test]
fn contact_sheet_has_one_tile_per_sampled_frame() {
    let Some(mut off) = offscreen() else { return };
    let m = common::walk(50, 30.0);
    let posed = Posed::new(&m);
    let frames: Vec<usize> = (0..50).step_by(10).collect();
    let img = sheet::contact_sheet(&mut off, &posed, None, &frames, (64, 48), 3).expect("sheet");
    assert_eq!(img.dimensions(), (192, 96));
    // The sixth slot is empty: sheet background only.
    let empty = img.get_pixel(2 * 64 + 32, 48 + 24);
    assert_eq!(empty.0, [14, 15, 18, 255]);
}

fn nemf(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_nemf")).args(args).output().expect("run nemf")
}

#[test]
fn render_cli_writes_pngs_and_rejects_bad_requests() {
    if offscreen().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bvh = dir.path().join("walk.bvh");
    nemf::motion::bvh::save(&common::walk(40, 30.0), &bvh, None).unwrap();
    let out = dir.path().join("f.png");
    let o = nemf(&["render", bvh.to_str().unwrap(), "--frame", "5", "--out", out.to_str().unwrap(), "--width", "160", "--height", "90", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(160), Some(90)));
    assert_eq!(image::open(&out).unwrap().to_rgba8().dimensions(), (160, 90));
    let sheet_out = dir.path().join("s.png");
    let o = nemf(&[
        "render",
        bvh.to_str().unwrap(),
        "--sheet",
        "--every",
        "10",
        "--columns",
        "2",
        "--width",
        "50",
        "--height",
        "40",
        "--compare",
        bvh.to_str().unwrap(),
        "--out",
        sheet_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image::open(&sheet_out).unwrap().to_rgba8().dimensions(), (100, 80));
    // Bad requests: exit 2 with a message naming the problem, no file written.
    let bad = dir.path().join("bad.png");
    for (args, needle) in [
        (vec!["render", bvh.to_str().unwrap(), "--frame", "40", "--out", bad.to_str().unwrap()], "--frame"),
        (vec!["render", bvh.to_str().unwrap(), "--width", "0", "--height", "10", "--out", bad.to_str().unwrap()], "size"),
        (vec!["render", "/nonexistent/x.bvh", "--out", bad.to_str().unwrap()], "/nonexistent/x.bvh"),
        (vec!["render", bvh.to_str().unwrap(), "--sheet", "--every", "0", "--out", bad.to_str().unwrap()], "--every"),
    ] {
        let o = nemf(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!bad.exists());
    }
}

#[test]
fn render_draws_the_body_by_default_and_the_bones_with_bones() {
    if offscreen().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("walk.bvh");
    nemf::motion::bvh::save(&common::walk(30, 30.0), &clip, None).unwrap();
    let (body, bones) = (dir.path().join("body.png"), dir.path().join("bones.png"));
    for (out, extra) in [(&body, None), (&bones, Some("--bones"))] {
        let mut args = vec!["render", clip.to_str().unwrap(), "--out", out.to_str().unwrap(), "--frame", "10", "--width", "320", "--height", "180"];
        args.extend(extra);
        let o = nemf(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (a, b) = (image::open(&body).unwrap().to_rgba8(), image::open(&bones).unwrap().to_rgba8());
    let differ = a.pixels().zip(b.pixels()).filter(|(x, y)| x.0.iter().zip(y.0.iter()).any(|(p, q)| p.abs_diff(*q) > 40)).count();
    assert!(differ > 800, "the body and the bones differ in {differ} pixels");
}
