//! Who made an in-between, as the benchmarks report it: the prior or one of
//! the baselines it is measured against.

use serde::Serialize;

/// Who made an in-between: the prior, or a baseline it is measured against.
/// JSON: `"nemf"`, `"slerp"`, `"inertialization"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Nemf,
    Slerp,
    Inertialization,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Nemf => "nemf",
            Method::Slerp => "slerp",
            Method::Inertialization => "inertialization",
        }
    }
}
