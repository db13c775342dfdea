//! The motion core: every other module reads these types.

pub mod bvh;
pub mod dataset;
pub mod features;
pub mod ik;
pub mod interp;
pub mod mesh;
pub mod rotation;
pub mod skeleton;
pub mod units;

pub use skeleton::{Channel, EndSite, Joint, Motion, Skeleton, WorldPose};
