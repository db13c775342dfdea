# Blender: a Bandai BVH re-rigged as a HumanIK character (Character1_* names
# under Character1_Reference) or as a game rig with IK control bones beside
# the hips, exported as binary FBX; then Blender's import of that FBX gives
# the reference joint positions (JSON), as in blender_roundtrip.py.
import bpy, json, sys
src, dst, out, style = sys.argv[1:5]
hik = {"joint_Root": "Character1_Reference", "Hips": "Character1_Hips", "Spine": "Character1_Spine", "Chest": "Character1_Spine1",
       "Neck": "Character1_Neck", "Head": "Character1_Head"}
for s, S in (("L", "Left"), ("R", "Right")):
    hik.update({f"Shoulder_{s}": f"Character1_{S}Shoulder", f"UpperArm_{s}": f"Character1_{S}Arm", f"LowerArm_{s}": f"Character1_{S}ForeArm",
                f"Hand_{s}": f"Character1_{S}Hand", f"UpperLeg_{s}": f"Character1_{S}UpLeg", f"LowerLeg_{s}": f"Character1_{S}Leg",
                f"Foot_{s}": f"Character1_{S}Foot", f"Toes_{s}": f"Character1_{S}ToeBase"})
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(filepath=src, global_scale=0.01, rotate_mode='NATIVE', axis_forward='-Z', axis_up='Y', update_scene_fps=True, update_scene_duration=True)
arm = [o for o in bpy.context.scene.objects if o.type == 'ARMATURE'][0]
f0, f1 = map(int, arm.animation_data.action.frame_range)
bpy.context.scene.frame_start, bpy.context.scene.frame_end = f0, f1
bpy.context.view_layer.objects.active = arm
if style == "humanik":
    for b in arm.data.bones:
        if b.name in hik:
            b.name = hik[b.name]
else:
    bpy.ops.object.mode_set(mode='EDIT')
    eb = arm.data.edit_bones
    root = eb["joint_Root"]
    for name, at in (("LeftFootIK", "Foot_L"), ("RightFootIK", "Foot_R"), ("LeftHandIK_Ctrl", "Hand_L"), ("RightHandIK_Ctrl", "Hand_R")):
        b = eb.new(name); b.head = eb[at].head.copy(); b.tail = b.head.copy(); b.tail.z += 0.1; b.parent = root
    bpy.ops.object.mode_set(mode='OBJECT')
bpy.ops.export_scene.fbx(filepath=dst, add_leaf_bones=False, bake_anim=True, bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False, bake_anim_simplify_factor=0.0)
e0, e1 = bpy.context.scene.frame_start, bpy.context.scene.frame_end
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.fbx(filepath=dst, automatic_bone_orientation=False, anim_offset=0.0)
arm = [o for o in bpy.context.scene.objects if o.type == 'ARMATURE'][0]
print('imported action range', arm.animation_data.action.frame_range, 'exported', e0, e1)
f0, f1 = e0, e1
frames = []
for f in range(f0, f1 + 1):
    bpy.context.scene.frame_set(f)
    frames.append({b.name: list(arm.matrix_world @ b.head) for b in arm.pose.bones})
json.dump({"frames": frames}, open(out, "w"))
