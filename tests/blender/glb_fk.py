# Blender's glTF importer as the reference for our .glb export: bone head
# world positions of every frame (Blender's metres, Z up) as JSON, in the
# format compare_fk.py reads, and what the file brought (meshes, skin, images).
import bpy, json, sys
glb, out, fps = sys.argv[1], sys.argv[2], int(sys.argv[3])  # fps: the clip's frame rate
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.context.scene.render.fps = fps  # the importer keys Blender frames at the scene's rate
bpy.ops.import_scene.gltf(filepath=glb)
arm = [o for o in bpy.context.scene.objects if o.type == 'ARMATURE'][0]
meshes = [o for o in bpy.context.scene.objects if o.type == 'MESH']
act = arm.animation_data.action
f0, f1 = map(int, act.frame_range)
frames = []
for f in range(f0, f1 + 1):
    bpy.context.scene.frame_set(f)
    frames.append({b.name: list(arm.matrix_world @ b.head) for b in arm.pose.bones})
info = {"meshes": len(meshes), "vertices": sum(len(m.data.vertices) for m in meshes),
        "skinned": sum(1 for m in meshes if any(md.type == 'ARMATURE' for md in m.modifiers)), "images": len(bpy.data.images)}
print(json.dumps(info))
json.dump({"fps": bpy.context.scene.render.fps, "frames": frames, "info": info}, open(out, "w"))
