use super::*;

#[test]
fn sides_from_every_marker() {
    for n in ["LeftArm", "mixamorig:LeftHand", "UpperArm_L", "L_Hip", "LHipJoint", "hand.L", "thigh_l", "Left_knee"] {
        assert_eq!(side_of(n), Some(Side::Left), "{n}");
    }
    for n in ["RightArm", "Hand_R", "R_Wrist", "RShoulder", "calf_r", "foot.R"] {
        assert_eq!(side_of(n), Some(Side::Right), "{n}");
    }
    for n in ["Hips", "Spine1", "Neck", "LowerBack", "Root", "Head"] {
        assert_eq!(side_of(n), None, "{n}");
    }
    assert_eq!(normalise("mixamorig:Left_Fore.Arm"), "leftforearm");
}
