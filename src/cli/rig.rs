//! Bring your own skeleton from the command line: `nemf map` shows how a
//! rig's joints are read, `nemf retarget` moves motion between rigs,
//! `nemf mirror` swaps a clip's left and right.

use anyhow::{Context as _, Result};

use super::args::{MapArgs, MirrorArgs, RetargetArgs};
use super::{load, load_map, load_prior, say, say_json};
use nemf::edit::foreign;
use nemf::rig::JointMap;

pub fn map(a: MapArgs) -> Result<()> {
    let m = load(&a.file)?;
    let file = load_map(a.map.as_deref())?;
    let jm = JointMap::resolve(&m.skeleton, file.as_ref()).with_context(|| format!("{}:0", a.file.display()))?;
    let j = jm.to_json(&m.skeleton);
    if a.json {
        return say_json(&j);
    }
    say(format_args!("{}: {} ({:.0} % of the prior's roles)", a.file.display(), j.preset.as_deref().unwrap_or("matched by hierarchy"), j.coverage * 100.0))?;
    for (role, &joint) in &jm.roles {
        say(format_args!("  {:<12} {}", role.name(), m.skeleton.joints[joint].name))?;
    }
    if !j.unmapped.is_empty() {
        say(format_args!("  no role (keep their own motion): {}", j.unmapped.join(", ")))?;
    }
    Ok(())
}

pub fn retarget(a: RetargetArgs) -> Result<()> {
    let m = load(&a.input)?;
    let target = load(&a.onto)?;
    let (map_in, map_onto) = (load_map(a.map.as_deref())?, load_map(a.onto_map.as_deref())?);
    let prior = load_prior(a.model.as_deref())?;
    let (on_prior, _) = foreign::onto_prior(&prior, &m, map_in.as_ref()).with_context(|| format!("{}:0", a.input.display()))?;
    let out = foreign::onto(&prior, &on_prior, &target, map_onto.as_ref()).with_context(|| format!("{}:0", a.onto.display()))?;
    super::save(&out, &a.out, Some(&a.onto))?;
    eprintln!("wrote {} ({} frames on {}'s {} joints)", a.out.display(), out.frames(), a.onto.display(), out.joints());
    Ok(())
}

pub fn mirror(a: MirrorArgs) -> Result<()> {
    let m = load(&a.input)?;
    let file = load_map(a.map.as_deref())?;
    let ctx = || format!("{}:0", a.input.display());
    let jm = JointMap::resolve(&m.skeleton, file.as_ref()).with_context(ctx)?;
    let prior = load_prior(a.model.as_deref())?;
    let mirror = nemf::rig::mirror::Mirror::for_clip(&m, &jm, &prior.meta.skeleton).with_context(ctx)?;
    let out = mirror.apply(&m);
    super::save(&out, &a.out, Some(&a.input))?;
    let off = mirror.asymmetry(&m, &out, &jm) * nemf::eval::metrics::units_to_cm(&m);
    eprintln!("wrote {} ({} frames; mapped joints within {off:.2} cm of the reflected clip: the body's own asymmetry)", a.out.display(), out.frames());
    Ok(())
}
