# Blender (bpy) as the reference: BVH -> FBX (binary 7.4, Blender's exporter),
# then Blender's FBX importer reads it back; bone head world positions of
# every frame are written as JSON (Blender's metres and Z up, as it has them).
import bpy, json, sys
src, fbx, out = sys.argv[1:4]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(filepath=src, global_scale=0.01, rotate_mode='NATIVE', axis_forward='-Z', axis_up='Y', update_scene_fps=True, update_scene_duration=True)
arm = [o for o in bpy.context.scene.objects if o.type == 'ARMATURE'][0]
act = arm.animation_data.action
f0, f1 = map(int, act.frame_range)
bpy.context.scene.frame_start, bpy.context.scene.frame_end = f0, f1
bpy.ops.export_scene.fbx(filepath=fbx, use_selection=False, add_leaf_bones=False, bake_anim=True, bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False, bake_anim_simplify_factor=0.0)
e0, e1 = bpy.context.scene.frame_start, bpy.context.scene.frame_end
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.fbx(filepath=fbx, automatic_bone_orientation=False, anim_offset=0.0)
arm = [o for o in bpy.context.scene.objects if o.type == 'ARMATURE'][0]
act = arm.animation_data.action
print('imported action range', act.frame_range, 'exported', e0, e1)
f0, f1 = e0, e1
frames = []
for f in range(f0, f1 + 1):
    bpy.context.scene.frame_set(f)
    frames.append({b.name: list(arm.matrix_world @ b.head) for b in arm.pose.bones})
json.dump({"fps": bpy.context.scene.render.fps / bpy.context.scene.render.fps_base, "frames": frames}, open(out, "w"))
