//! What the studio works out from the document and keeps until its
//! inputs change: the body drawn for a skeleton, which joints are the
//! body's (picking prefers them), and the contact lanes of the shown take.

use std::sync::Arc;

use super::{StudioApp, files};
use crate::motion::Motion;

impl StudioApp {
    /// The body drawn for a motion's skeleton: the character's mesh from
    /// its file (FBX), else one generated from its bones
    /// (`motion::mesh::mannequin`), made once per skeleton.
    pub(super) fn body_of(&mut self, m: &Motion) -> Arc<crate::motion::mesh::SkinnedMesh> {
        let key = files::skeleton_key(&m.skeleton);
        if let Some(b) = self.characters.get(&key) {
            return b.clone();
        }
        if self.bodies.len() > 32 {
            self.bodies.clear();
        }
        self.bodies.entry(key).or_insert_with(|| Arc::new(crate::motion::mesh::mannequin(m))).clone()
    }

    /// Which joints of a skeleton are the body's (see `ViewInput::body_joints`),
    /// worked out once per skeleton.
    pub(super) fn body_joints_of(&mut self, m: &Motion) -> Arc<Vec<bool>> {
        let key = files::skeleton_key(&m.skeleton);
        if self.body_joints.len() > 32 {
            self.body_joints.clear();
        }
        self.body_joints.entry(key).or_insert_with(|| Arc::new(body_joints(&m.skeleton))).clone()
    }

    /// The contact lanes for the active clip: its feet and hands, and the
    /// contacts the cleanup finds on its take (found again when either changes).
    pub(super) fn hold_lanes(&mut self) -> Arc<crate::app::holds::HoldLanes> {
        let (Some(clip), Some(take)) = (self.doc.active_clip().map(|c| c.motion.clone()), self.doc.take_of(self.doc.active)) else {
            return Arc::default();
        };
        let key = (Arc::as_ptr(&clip) as usize, Arc::as_ptr(&take) as usize);
        if let Some((k, lanes)) = &self.hold_lanes
            && *k == key
        {
            return lanes.clone();
        }
        let effectors = crate::app::parts::contact_joints(&clip.skeleton).into_iter().map(|(j, l)| (j, l.to_string())).collect();
        let lanes = Arc::new(crate::app::holds::HoldLanes { effectors, detected: crate::app::holds::detected(&clip, &take) });
        self.hold_lanes = Some((key, lanes.clone()));
        lanes
    }
}

/// The joints that have a humanoid role or lie above one (the spine between
/// hips and chest, a root above the hips); on a rig where no role is found,
/// every joint.
pub fn body_joints(s: &crate::motion::Skeleton) -> Vec<bool> {
    let map = crate::rig::JointMap::detect(s);
    let mut body = vec![map.roles.is_empty(); s.joints.len()];
    for &j in map.roles.values() {
        let mut a = Some(j);
        while let Some(k) = a.filter(|&k| k < body.len() && !body[k]) {
            body[k] = true;
            a = s.joints[k].parent;
        }
    }
    body
}
