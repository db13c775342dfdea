# A textured character for the export check, made with Blender (bpy): the
# skeleton of a BVH clip, a box around every bone joined into one mesh,
# skinned by envelope weights, with a base-colour image texture (saved
# beside it),
# exported as binary FBX 7.4 with the texture embedded.
import bpy, sys
src, fbx = sys.argv[1:3]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(filepath=src, global_scale=0.01, rotate_mode='NATIVE', axis_forward='-Z', axis_up='Y', update_scene_fps=True, update_scene_duration=True)
arm = [o for o in bpy.context.scene.objects if o.type == 'ARMATURE'][0]
parts = []
for b in arm.data.bones:
    head, tail = arm.matrix_world @ b.head_local, arm.matrix_world @ b.tail_local
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(head + tail) / 2)
    c = bpy.context.active_object
    d = tail - head
    c.scale = (0.06, 0.06, max(d.length, 0.02))
    c.rotation_mode = 'QUATERNION'
    c.rotation_quaternion = d.to_track_quat('Z', 'Y')
    parts.append(c)
bpy.ops.object.select_all(action='DESELECT')
for c in parts:
    c.select_set(True)
bpy.context.view_layer.objects.active = parts[0]
bpy.ops.object.join()
body = bpy.context.active_object
body.name = "Body"
bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
img = bpy.data.images.new("skin", 64, 64)
img.generated_type = 'COLOR_GRID'
img.filepath_raw = fbx[:-4] + "-skin.png"
img.file_format = 'PNG'
img.save()
mat = bpy.data.materials.new("Skin")
mat.use_nodes = True
tex = mat.node_tree.nodes.new('ShaderNodeTexImage')
tex.image = img
bsdf = mat.node_tree.nodes["Principled BSDF"]
mat.node_tree.links.new(tex.outputs['Color'], bsdf.inputs['Base Color'])
body.data.materials.append(mat)
bpy.ops.object.select_all(action='DESELECT')
body.select_set(True)
arm.select_set(True)
bpy.context.view_layer.objects.active = arm
bpy.ops.object.parent_set(type='ARMATURE_ENVELOPE')
act = arm.animation_data.action
f0, f1 = map(int, act.frame_range)
bpy.context.scene.frame_start, bpy.context.scene.frame_end = f0, f1
bpy.ops.export_scene.fbx(filepath=fbx, use_selection=False, add_leaf_bones=False, bake_anim=True, path_mode='COPY', embed_textures=True,
                         bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False, bake_anim_simplify_factor=0.0)
print("wrote", fbx, len(body.data.vertices), "vertices")
