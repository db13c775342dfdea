//! BVH import and export (the writer is in `write`).
//!
//! The parser is iterative (no recursion, so deep nesting cannot overflow the
//! stack), never trusts the `Frames:` count for allocation, and reports every
//! problem as a [`BvhError`] carrying the 1-based line it was found on.

use std::path::Path;

use glam::{Quat, Vec3};

mod write;

pub use write::{save, write};

use super::rotation::Axis;
use super::skeleton::{Channel, EndSite, Joint, Motion, Skeleton};

/// Deeper hierarchies than this are rejected: no real skeleton comes close.
pub const MAX_DEPTH: usize = 1024;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{line}: {reason}")]
pub struct BvhError {
    /// 1-based line number; 0 for problems with the file as a whole.
    pub line: usize,
    pub reason: String,
}

fn err<T>(line: usize, reason: impl Into<String>) -> Result<T, BvhError> {
    Err(BvhError { line, reason: reason.into() })
}

/// A file-level failure: the path and the parse error.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{path}:{}: {}", .err.line, .err.reason)]
    Parse { path: String, err: BvhError },
    #[error("{path}:0: cannot read file: {source}")]
    Io { path: String, source: std::io::Error },
}

impl LoadError {
    pub fn line(&self) -> usize {
        match self {
            LoadError::Parse { err, .. } => err.line,
            LoadError::Io { .. } => 0,
        }
    }
}

pub fn load(path: &Path) -> Result<Motion, LoadError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| LoadError::Io { path: p.clone(), source })?;
    parse_bytes(&bytes).map_err(|err| LoadError::Parse { path: p, err })
}

/// Parses raw bytes, rejecting binary content with the line it starts on.
pub fn parse_bytes(bytes: &[u8]) -> Result<Motion, BvhError> {
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return err(1, "empty file");
    }
    if let Some(pos) = bytes.iter().position(|&b| b == 0) {
        let line = 1 + bytes[..pos].iter().filter(|&&b| b == b'\n').count();
        return err(line, "binary data (NUL byte): not a text BVH file");
    }
    match std::str::from_utf8(bytes) {
        Ok(s) => parse(s),
        Err(e) => {
            let line = 1 + bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count();
            err(line, "invalid UTF-8: not a text BVH file")
        }
    }
}

struct Tok<'a> {
    text: &'a str,
    line: usize,
}

/// Whitespace-separated tokens with their line numbers; `{`/`}` glued to a
/// word (as in `Hips{`) are split off.
fn tokenize<'a>(lines: &[&'a str]) -> Vec<Tok<'a>> {
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        for w in l.split_whitespace() {
            let mut rest = w;
            while !rest.is_empty() {
                if let Some(p) = rest.find(['{', '}']) {
                    if p > 0 {
                        out.push(Tok { text: &rest[..p], line: i + 1 });
                    }
                    out.push(Tok { text: &rest[p..p + 1], line: i + 1 });
                    rest = &rest[p + 1..];
                } else {
                    out.push(Tok { text: rest, line: i + 1 });
                    rest = "";
                }
            }
        }
    }
    out
}

fn parse_channel(s: &str) -> Option<Channel> {
    let l = s.to_ascii_lowercase();
    let axis = match l.as_bytes().first()? {
        b'x' => Axis::X,
        b'y' => Axis::Y,
        b'z' => Axis::Z,
        _ => return None,
    };
    match &l[1..] {
        "position" => Some(Channel::Position(axis)),
        "rotation" => Some(Channel::Rotation(axis)),
        _ => None,
    }
}

fn parse_num(s: &str, line: usize, what: &str) -> Result<f32, BvhError> {
    let v: f64 = match s.parse() {
        Ok(v) => v,
        Err(_) => return err(line, format!("expected a number for {what}, found '{}'", clip(s))),
    };
    if !v.is_finite() {
        return err(line, format!("{what} is not finite ('{}')", clip(s)));
    }
    if v.abs() > f32::MAX as f64 {
        return err(line, format!("{what} out of range ('{}')", clip(s)));
    }
    Ok(v as f32)
}

/// At most 32 characters of the file's text for a message, control
/// characters escaped (a message is one printable line).
fn clip(s: &str) -> String {
    crate::escape_controls(&s.chars().take(32).collect::<String>())
}

fn is_keyword(s: &str) -> bool {
    matches!(s.to_ascii_uppercase().as_str(), "ROOT" | "JOINT" | "END" | "OFFSET" | "CHANNELS" | "{" | "}" | "MOTION" | "HIERARCHY")
}

/// What the hierarchy parser has open on its stack.
enum Open {
    Joint { idx: usize, brace_line: usize },
    EndSite { parent: usize, brace_line: usize, offset: Option<Vec3> },
}

pub fn parse(text: &str) -> Result<Motion, BvhError> {
    let lines: Vec<&str> = text.lines().collect();
    // Split at the MOTION line so the frame data is read row by row.
    let motion_line = lines.iter().position(|l| l.trim().eq_ignore_ascii_case("MOTION") || l.trim_start().to_ascii_uppercase().starts_with("MOTION"));
    let hier_end = motion_line.unwrap_or(lines.len());
    let toks = tokenize(&lines[..hier_end]);
    if toks.is_empty() || !toks[0].text.eq_ignore_ascii_case("HIERARCHY") {
        let line = toks.first().map_or(1, |t| t.line);
        return err(line, "missing HIERARCHY at the start of the file");
    }
    let skeleton = parse_hierarchy(&toks[1..], hier_end)?;
    let Some(ml) = motion_line else {
        return err(lines.len().max(1), "missing MOTION section");
    };
    let (rotations, translations, fps) = parse_motion(&lines, ml, &skeleton)?;
    Ok(Motion { skeleton, fps, rotations, translations })
}

fn parse_hierarchy(toks: &[Tok], end_line: usize) -> Result<Skeleton, BvhError> {
    let mut joints: Vec<Joint> = Vec::new();
    let mut end_sites = Vec::new();
    let mut stack: Vec<Open> = Vec::new();
    let mut i = 0;
    let mut offsets_seen: Vec<bool> = Vec::new();
    let mut channels_seen: Vec<bool> = Vec::new();
    while i < toks.len() {
        let t = &toks[i];
        let up = t.text.to_ascii_uppercase();
        match up.as_str() {
            "ROOT" | "JOINT" => {
                let parent = match stack.last() {
                    None if up == "ROOT" => None,
                    None => return err(t.line, "JOINT outside of any ROOT"),
                    Some(Open::EndSite { .. }) => return err(t.line, "JOINT inside an End Site"),
                    Some(Open::Joint { idx, .. }) => Some(*idx),
                };
                if up == "ROOT" && parent.is_some() {
                    return err(t.line, "ROOT inside another joint");
                }
                if stack.len() >= MAX_DEPTH {
                    return err(t.line, format!("hierarchy nested deeper than {MAX_DEPTH} levels"));
                }
                // The name is every token on this line up to a '{'.
                let mut name_parts = Vec::new();
                i += 1;
                while i < toks.len() && toks[i].line == t.line && toks[i].text != "{" {
                    name_parts.push(toks[i].text);
                    i += 1;
                }
                if name_parts.is_empty() {
                    return err(t.line, format!("{} without a name", t.text));
                }
                if i >= toks.len() || toks[i].text != "{" {
                    let line = toks.get(i).map_or(t.line, |x| x.line);
                    return err(line, format!("expected '{{' after {} {}", t.text, name_parts.join(" ")));
                }
                let brace_line = toks[i].line;
                i += 1;
                joints.push(Joint { name: name_parts.join(" "), parent, offset: Vec3::ZERO, channels: vec![] });
                offsets_seen.push(false);
                channels_seen.push(false);
                stack.push(Open::Joint { idx: joints.len() - 1, brace_line });
            }
            "END" => {
                let parent = match stack.last() {
                    Some(Open::Joint { idx, .. }) => *idx,
                    _ => return err(t.line, "End Site outside of a joint"),
                };
                i += 1;
                if i < toks.len() && toks[i].text.eq_ignore_ascii_case("SITE") {
                    i += 1;
                } else {
                    return err(t.line, "expected 'End Site'");
                }
                while i < toks.len() && toks[i].line == t.line && toks[i].text != "{" {
                    i += 1; // Some writers name End Sites; the name is not needed.
                }
                if i >= toks.len() || toks[i].text != "{" {
                    return err(toks.get(i).map_or(t.line, |x| x.line), "expected '{' after End Site");
                }
                stack.push(Open::EndSite { parent, brace_line: toks[i].line, offset: None });
                i += 1;
            }
            "OFFSET" => {
                let mut v = [0f32; 3];
                for (k, slot) in v.iter_mut().enumerate() {
                    let Some(n) = toks.get(i + 1 + k) else {
                        return err(t.line, "OFFSET needs 3 numbers");
                    };
                    if is_keyword(n.text) {
                        return err(n.line, format!("OFFSET needs 3 numbers, found '{}'", clip(n.text)));
                    }
                    *slot = parse_num(n.text, n.line, "OFFSET")?;
                }
                let off = Vec3::from(v);
                match stack.last_mut() {
                    Some(Open::Joint { idx, .. }) => {
                        if offsets_seen[*idx] {
                            return err(t.line, "second OFFSET in one joint");
                        }
                        offsets_seen[*idx] = true;
                        joints[*idx].offset = off;
                    }
                    Some(Open::EndSite { offset, .. }) => {
                        if offset.is_some() {
                            return err(t.line, "second OFFSET in one End Site");
                        }
                        *offset = Some(off);
                    }
                    None => return err(t.line, "OFFSET outside of a joint"),
                }
                i += 4;
            }
            "CHANNELS" => {
                let idx = match stack.last() {
                    Some(Open::Joint { idx, .. }) => *idx,
                    Some(Open::EndSite { .. }) => return err(t.line, "CHANNELS inside an End Site"),
                    None => return err(t.line, "CHANNELS outside of a joint"),
                };
                if channels_seen[idx] {
                    return err(t.line, "second CHANNELS in one joint");
                }
                channels_seen[idx] = true;
                let Some(nt) = toks.get(i + 1) else {
                    return err(t.line, "CHANNELS needs a count");
                };
                let n: usize = match nt.text.parse() {
                    Ok(n) if n <= 6 => n,
                    Ok(n) => return err(nt.line, format!("CHANNELS count {n} is more than 6")),
                    Err(_) => return err(nt.line, format!("CHANNELS count must be an integer, found '{}'", clip(nt.text))),
                };
                let mut chans = Vec::with_capacity(n);
                let mut k = i + 2;
                while chans.len() < n {
                    let Some(ct) = toks.get(k) else {
                        return err(t.line, format!("CHANNELS says {n} but lists {}", chans.len()));
                    };
                    match parse_channel(ct.text) {
                        Some(c) => {
                            if chans.contains(&c) {
                                return err(ct.line, format!("duplicate channel '{}'", ct.text));
                            }
                            chans.push(c)
                        }
                        None if is_keyword(ct.text) => {
                            return err(t.line, format!("CHANNELS says {n} but lists {}", chans.len()));
                        }
                        None => return err(ct.line, format!("unknown channel name '{}'", clip(ct.text))),
                    }
                    k += 1;
                }
                if let Some(extra) = toks.get(k) {
                    if parse_channel(extra.text).is_some() {
                        return err(extra.line, format!("CHANNELS says {n} but lists more"));
                    }
                    if extra.line == t.line && !is_keyword(extra.text) {
                        return err(extra.line, format!("unknown channel name '{}'", clip(extra.text)));
                    }
                }
                joints[idx].channels = chans;
                i = k;
            }
            "{" => return err(t.line, "unexpected '{'"),
            "}" => {
                match stack.pop() {
                    None => return err(t.line, "unmatched '}'"),
                    Some(Open::EndSite { parent, offset, .. }) => {
                        let Some(offset) = offset else {
                            return err(t.line, "End Site without OFFSET");
                        };
                        end_sites.push(EndSite { parent, offset });
                    }
                    Some(Open::Joint { idx, .. }) => {
                        if !offsets_seen[idx] {
                            return err(t.line, format!("joint '{}' has no OFFSET", joints[idx].name));
                        }
                    }
                }
                i += 1;
            }
            _ => {
                if stack.is_empty() && joints.is_empty() {
                    return err(t.line, format!("expected ROOT, found '{}'", clip(t.text)));
                }
                return err(t.line, format!("unexpected '{}' in HIERARCHY", clip(t.text)));
            }
        }
    }
    if let Some(open) = stack.last() {
        let line = match open {
            Open::Joint { brace_line, .. } | Open::EndSite { brace_line, .. } => *brace_line,
        };
        return err(end_line.max(1), format!("unbalanced braces: '{{' opened at line {line} is never closed"));
    }
    if joints.is_empty() {
        return err(end_line.max(1), "HIERARCHY has no ROOT");
    }
    Ok(Skeleton { joints, end_sites })
}

type MotionData = (Vec<Quat>, Vec<Vec3>, f32);

fn parse_motion(lines: &[&str], ml: usize, skel: &Skeleton) -> Result<MotionData, BvhError> {
    let first = lines[ml].trim();
    if first.len() > 6 && !first[6..].trim().is_empty() {
        return err(ml + 1, format!("unexpected text after MOTION: '{}'", clip(first[6..].trim())));
    }
    // The next two non-empty lines are "Frames:" and "Frame Time:".
    let mut idx = ml + 1;
    let next_line = |idx: &mut usize| -> Option<(usize, &str)> {
        while *idx < lines.len() {
            let l = lines[*idx].trim();
            *idx += 1;
            if !l.is_empty() {
                return Some((*idx, l));
            }
        }
        None
    };
    let Some((fl, frames_line)) = next_line(&mut idx) else {
        return err(lines.len(), "missing 'Frames:' after MOTION");
    };
    let Some(rest) = strip_prefix_ci(frames_line, "Frames:") else {
        return err(fl, format!("expected 'Frames:', found '{}'", clip(frames_line)));
    };
    let declared: u64 = match rest.trim().parse() {
        Ok(n) => n,
        Err(_) => return err(fl, format!("frame count must be a non-negative integer, found '{}'", clip(rest.trim()))),
    };
    let Some((tl, time_line)) = next_line(&mut idx) else {
        return err(fl, "missing 'Frame Time:'");
    };
    let Some(rest) = strip_prefix_ci(time_line, "Frame Time:") else {
        return err(tl, format!("expected 'Frame Time:', found '{}'", clip(time_line)));
    };
    let ft = parse_num(rest.trim(), tl, "Frame Time")?;
    if ft <= 0.0 {
        return err(tl, format!("Frame Time must be positive, found {ft}"));
    }
    let mut fps = 1.0 / ft as f64;
    if (fps - fps.round()).abs() < 1e-3 {
        fps = fps.round();
    }
    let nchan: usize = skel.joints.iter().map(|j| j.channels.len()).sum();
    let nj = skel.len();
    // Never allocate from the declared count: the data itself bounds it.
    let remaining = lines.len().saturating_sub(idx);
    let cap = (declared as usize).min(remaining);
    let mut rotations = Vec::with_capacity(cap * nj);
    let mut translations = Vec::with_capacity(cap * nj);
    let mut values = Vec::with_capacity(nchan);
    let mut rows = 0u64;
    let orders: Vec<Vec<Channel>> = skel.joints.iter().map(|j| j.channels.clone()).collect();
    for (li, l) in lines.iter().enumerate().skip(idx) {
        let line = li + 1;
        if l.trim().is_empty() {
            continue;
        }
        if rows >= declared {
            return err(line, format!("more frame rows than 'Frames: {declared}' (line {fl})"));
        }
        values.clear();
        for w in l.split_whitespace() {
            if values.len() == nchan {
                return err(line, format!("row has more than the {nchan} values the channels need"));
            }
            values.push(parse_num(w, line, "channel value")?);
        }
        if values.len() != nchan {
            return err(line, format!("row has {} values, the channels need {nchan}", values.len()));
        }
        let mut c = 0;
        for (j, chans) in orders.iter().enumerate() {
            let mut q = Quat::IDENTITY;
            let mut t = skel.joints[j].offset;
            for ch in chans {
                let v = values[c];
                c += 1;
                match ch {
                    Channel::Position(a) => t[a.index()] = v,
                    Channel::Rotation(a) => q *= Quat::from_axis_angle(a.unit(), v.to_radians()),
                }
            }
            rotations.push(q.normalize());
            translations.push(t);
        }
        rows += 1;
    }
    if rows != declared {
        return err(fl, format!("'Frames: {declared}' but the file has {rows} frame rows"));
    }
    Ok((rotations, translations, fps as f32))
}

fn strip_prefix_ci<'a>(s: &'a str, prefix: &str) -> Option<&'a str> {
    let n = prefix.len();
    if s.len() >= n && s.is_char_boundary(n) && s[..n].eq_ignore_ascii_case(prefix) {
        return Some(&s[n..]);
    }
    // Accept "Frame Time:" written with several spaces or tabs.
    let norm: String = s.split_whitespace().collect::<Vec<_>>().join(" ");
    if norm.len() >= n && norm.is_char_boundary(n) && norm[..n].eq_ignore_ascii_case(prefix) {
        let words = prefix.split_whitespace().count();
        let mut rest = s;
        for _ in 0..words {
            rest = rest.trim_start();
            let end = rest.find(char::is_whitespace).unwrap_or(rest.len());
            rest = &rest[end..];
        }
        return Some(rest);
    }
    None
}
