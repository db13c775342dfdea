//! BVH import: dialects real tools write, and malformed files that must fail
//! with the right line and reason — never a panic.

use glam::Vec3;
use nemf::motion::bvh::{self, BvhError};

/// Two joints, ZXY root with positions, XYZ child; frame 1 rotates the root.
const BASIC: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 0 0 0 0 0 0
1 2 3 90 0 0 0 0 0
";

fn parse_err(text: &str) -> BvhError {
    match bvh::parse(text) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e,
    }
}

#[test]
fn basic_file_and_fk() {
    let m = bvh::parse(BASIC).unwrap();
    assert_eq!(m.joints(), 2);
    assert_eq!(m.frames(), 2);
    assert_eq!(m.fps, 30.0);
    assert_eq!(m.skeleton.end_sites.len(), 1);
    let w = m.fk();
    // Frame 0: chest straight above the root.
    assert!((w.frame_positions(0)[1] - Vec3::new(1.0, 12.0, 3.0)).length() < 1e-5);
    // Frame 1: 90° about Z sends +Y to −X.
    assert!((w.frame_positions(1)[1] - Vec3::new(-9.0, 2.0, 3.0)).length() < 1e-4);
    let ends = m.end_site_positions(&w, 1);
    assert!((ends[0] - Vec3::new(-14.0, 2.0, 3.0)).length() < 1e-4);
}

#[test]
fn tabs_crlf_scientific_and_braces_on_name_lines() {
    let text = "HIERARCHY\r\nROOT\tHips {\r\n\tOFFSET\t0.0e0 0 0\r\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n\tJOINT Chest{\r\n\t\tOFFSET 0 1.0E1 0\r\n\t\tCHANNELS 3 Xrotation Yrotation Zrotation\r\n\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 5 0\r\n\t\t}\r\n\t}\r\n}\r\nMOTION\r\nFrames:\t1\r\nFrame Time:\t3.333333e-2\r\n1e0 2 3 9.0E+1 0 0 0 -0 0\r\n";
    let m = bvh::parse(text).unwrap();
    assert_eq!(m.joints(), 2);
    assert_eq!(m.fps, 30.0);
    let w = m.fk();
    assert!((w.frame_positions(0)[1] - Vec3::new(-9.0, 2.0, 3.0)).length() < 1e-4);
}

#[test]
fn rotation_only_root_and_other_orders() {
    let text = "HIERARCHY
ROOT Root
{
  OFFSET 5 0 0
  CHANNELS 3 Yrotation Xrotation Zrotation
  JOINT Arm
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
  }
}
MOTION
Frames: 1
Frame Time: 0.01
90 0 0 0 0 0
";
    let m = bvh::parse(text).unwrap();
    assert_eq!(m.fps, 100.0);
    let w = m.fk();
    // The root keeps its offset as translation; 90° about Y sends +X to −Z.
    assert!((w.frame_positions(0)[0] - Vec3::new(5.0, 0.0, 0.0)).length() < 1e-5);
    assert!((w.frame_positions(0)[1] - Vec3::new(5.0, 0.0, -10.0)).length() < 1e-4);
}

#[test]
fn odd_frame_time_is_kept() {
    let text = BASIC.replace("Frame Time: 0.0333333", "Frame Time: 0.041666667");
    let m = bvh::parse(&text).unwrap();
    assert_eq!(m.fps, 24.0);
    let text = BASIC.replace("Frame Time: 0.0333333", "Frame Time: 0.007");
    assert!((bvh::parse(&text).unwrap().fps - 142.857).abs() < 1e-2);
}

#[test]
fn resample_to_project_rate() {
    let m = bvh::parse(BASIC).unwrap();
    let r = m.resample(60.0);
    assert_eq!(r.frames(), 3);
    // The middle frame is halfway through the 90° turn.
    let w = r.fk();
    let p = w.frame_positions(1)[1] - Vec3::new(1.0, 2.0, 3.0);
    assert!((p - Vec3::new(-(45f32.to_radians().sin()) * 10.0, 45f32.to_radians().cos() * 10.0, 0.0)).length() < 1e-3);
}

#[test]
fn empty_and_binary_files() {
    assert_eq!(bvh::parse_bytes(b"").unwrap_err().reason, "empty file");
    assert_eq!(bvh::parse_bytes(b"  \n\n").unwrap_err().line, 1);
    let mut bin = b"HIERARCHY\nROOT a\n".to_vec();
    bin.extend_from_slice(&[0, 159, 146, 150]);
    let e = bvh::parse_bytes(&bin).unwrap_err();
    assert_eq!(e.line, 3);
    assert!(e.reason.contains("binary"), "{e}");
    let e = bvh::parse_bytes(&[0xff, 0xfe, b'\n', 0x80]).unwrap_err();
    assert!(e.reason.contains("UTF-8"), "{e}");
}

#[test]
fn missing_sections() {
    let e = parse_err("ROOT Hips\n{\n}\n");
    assert_eq!(e.line, 1);
    assert!(e.reason.contains("HIERARCHY"), "{e}");
    let no_motion = BASIC.split("MOTION").next().unwrap().to_string();
    let e = parse_err(&no_motion);
    assert!(e.reason.contains("MOTION"), "{e}");
    let e = parse_err("HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n");
    assert!(e.reason.contains("no ROOT"), "{e}");
}

#[test]
fn unbalanced_braces() {
    let text = BASIC.replacen("    }\n  }\n}", "    }\n  }\n", 1);
    let e = parse_err(&text);
    assert!(e.reason.contains("never closed") && e.reason.contains("line 3"), "{e}");
    let text = BASIC.replacen("}\nMOTION", "}\n}\nMOTION", 1);
    let e = parse_err(&text);
    assert_eq!(e.line, 16);
    assert!(e.reason.contains("unmatched"), "{e}");
}

#[test]
fn bad_channels() {
    let e = parse_err(&BASIC.replace("Xrotation Yrotation Zrotation\n", "Xrotation Wrotation Zrotation\n"));
    assert_eq!(e.line, 9);
    assert!(e.reason.contains("unknown channel name 'Wrotation'"), "{e}");
    let e = parse_err(&BASIC.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation"));
    assert_eq!(e.line, 9);
    assert!(e.reason.contains("CHANNELS says 4 but lists 3"), "{e}");
    let e = parse_err(&BASIC.replace("CHANNELS 3 Xrotation", "CHANNELS 2 Xrotation"));
    assert!(e.reason.contains("lists more"), "{e}");
    let e = parse_err(&BASIC.replace("CHANNELS 3 Xrotation", "CHANNELS x Xrotation"));
    assert!(e.reason.contains("integer"), "{e}");
    let e = parse_err(&BASIC.replace("Xrotation Yrotation Zrotation\n", "Xrotation Xrotation Zrotation\n"));
    assert!(e.reason.contains("duplicate"), "{e}");
}

#[test]
fn bad_rows() {
    let e = parse_err(&BASIC.replace("1 2 3 90 0 0 0 0 0", "1 2 3 90 0 0 0 0"));
    assert_eq!(e.line, 20);
    assert!(e.reason.contains("row has 8 values, the channels need 9"), "{e}");
    let e = parse_err(&BASIC.replace("1 2 3 90 0 0 0 0 0", "1 2 3 90 0 0 0 0 0 7"));
    assert!(e.reason.contains("more than the 9"), "{e}");
    for bad in ["nan", "inf", "-inf", "NaN", "1e999"] {
        let e = parse_err(&BASIC.replace("1 2 3 90 0 0 0 0 0", &format!("1 2 3 {bad} 0 0 0 0 0")));
        assert_eq!(e.line, 20, "{bad}");
        assert!(e.reason.contains("not finite") || e.reason.contains("out of range"), "{bad}: {e}");
    }
    let e = parse_err(&BASIC.replace("1 2 3 90 0 0 0 0 0", "1 2 3 ninety 0 0 0 0 0"));
    assert!(e.reason.contains("'ninety'"), "{e}");
    let e = parse_err(&BASIC.replace("OFFSET 0 10 0", "OFFSET 0 ten 0"));
    assert_eq!(e.line, 8);
}

#[test]
fn frame_count_must_match() {
    let e = parse_err(&BASIC.replace("Frames: 2", "Frames: 3"));
    assert_eq!(e.line, 17);
    assert!(e.reason.contains("has 2 frame rows"), "{e}");
    let e = parse_err(&BASIC.replace("Frames: 2", "Frames: 1"));
    assert_eq!(e.line, 20);
    // An absurd count fails on the data, without allocating for it.
    let e = parse_err(&BASIC.replace("Frames: 2", "Frames: 1000000000000"));
    assert!(e.reason.contains("1000000000000"), "{e}");
    let e = parse_err(&BASIC.replace("Frames: 2", "Frames: 99999999999999999999999"));
    assert!(e.reason.contains("integer"), "{e}");
    let e = parse_err(&BASIC.replace("Frames: 2", "Frames: -2"));
    assert!(e.reason.contains("integer"), "{e}");
}

#[test]
fn frame_time_must_be_positive() {
    for ft in ["0", "-0.033", "0.0"] {
        let e = parse_err(&BASIC.replace("Frame Time: 0.0333333", &format!("Frame Time: {ft}")));
        assert_eq!(e.line, 18);
        assert!(e.reason.contains("positive"), "{ft}: {e}");
    }
    let e = parse_err(&BASIC.replace("Frame Time: 0.0333333", "Frame Time: fast"));
    assert!(e.reason.contains("'fast'"), "{e}");
    let e = parse_err(&BASIC.replace("Frame Time: 0.0333333", "Frame Time: nan"));
    assert!(e.reason.contains("not finite"), "{e}");
}

#[test]
fn very_deep_nesting_is_an_error_not_a_crash() {
    let depth = 100_000;
    let mut s = String::with_capacity(depth * 60);
    s.push_str("HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n");
    for i in 1..depth {
        s.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"));
    }
    for _ in 0..depth {
        s.push_str("}\n");
    }
    s.push_str("MOTION\nFrames: 0\nFrame Time: 0.1\n");
    let e = parse_err(&s);
    assert!(e.reason.contains("deeper than"), "{e}");
    assert!(e.line > 1000);
}

#[test]
fn structural_errors_name_their_line() {
    let e = parse_err(&BASIC.replace("  JOINT Chest\n  {", "  JOINT Chest\n  OFFSET 0 0 0"));
    assert!(e.reason.contains("expected '{'"), "{e}");
    let e = parse_err(&BASIC.replace("ROOT Hips", "ROOT"));
    assert!(e.reason.contains("without a name") || e.reason.contains("expected"), "{e}");
    let e = parse_err(&BASIC.replace("      OFFSET 0 5 0\n", ""));
    assert!(e.reason.contains("End Site without OFFSET"), "{e}");
    let e = parse_err(&BASIC.replace("Frames: 2", "Frame: 2"));
    assert_eq!(e.line, 17);
    assert!(e.reason.contains("Frames:"), "{e}");
    let e = parse_err(&BASIC.replace("  OFFSET 0 0 0\n", "  OFFSET 0 0 0\n  bogus\n"));
    assert_eq!(e.line, 5);
}

#[test]
fn many_mangled_inputs_never_panic() {
    // Truncate and corrupt a valid file at every position: every result must
    // be Ok or a typed error, never a panic.
    let bytes = BASIC.as_bytes();
    for cut in 0..bytes.len() {
        let _ = bvh::parse_bytes(&bytes[..cut]);
        let mut b = bytes.to_vec();
        b[cut] = b"{}9-x \n"[cut % 7];
        let _ = bvh::parse_bytes(&b);
    }
}
