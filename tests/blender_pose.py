"""Run by Blender (``blender -b --factory-startup --python tests/blender_pose.py -- BODY.glb OUT.json``): import a
jaxbody GLB with Blender's own glTF importer, report its armature, the posed mesh's bounds as Blender evaluates
the skin (world coordinates, Blender's Z-up), and how far the hand and the feet move when the left upper arm is
turned by 45 degrees about its bone's X axis. tests/test_rigged_export.py reads the JSON."""

import json
import math
import sys

import bpy
import numpy

# Debian's Blender 3.4 glTF importer uses numpy.bool, an alias NumPy 1.24 (Debian's) removed: restore it.
if "bool" not in numpy.__dict__:
    numpy.bool = bool

body, out = sys.argv[sys.argv.index("--") + 1:][:2]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=body)
armatures = [o for o in bpy.data.objects if o.type == "ARMATURE"]
meshes = [o for o in bpy.data.objects if o.type == "MESH"]


def evaluated(obj):
    bpy.context.view_layer.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = obj.evaluated_get(depsgraph).to_mesh()
    v = [tuple(obj.matrix_world @ p.co) for p in mesh.vertices]
    obj.evaluated_get(depsgraph).to_mesh_clear()
    return v


report = {"armatures": len(armatures), "meshes": len(meshes),
          "bones": len(armatures[0].data.bones) if armatures else 0}
if armatures and meshes:
    arm, obj = armatures[0], meshes[0]
    before = evaluated(obj)
    bone = arm.pose.bones["upperarm01.L"]
    bone.rotation_mode = "XYZ"
    bone.rotation_euler = (math.radians(45.0), 0.0, 0.0)
    after = evaluated(obj)
    moved = [math.dist(a, b) for a, b in zip(after, before)]
    groups = {g.index: g.name for g in obj.vertex_groups}

    def members(prefixes):
        return [i for i, v in enumerate(obj.data.vertices)
                if any(groups[g.group].startswith(prefixes) and g.weight > 0.5 for g in v.groups)]

    hand = [i for i in members(("wrist.L", "finger", "metacarpal")) if before[i][0] > 0]  # the left (+x) hand
    feet = members(("foot", "toe"))
    report.update(lo=[min(p[k] for p in before) for k in range(3)], hi=[max(p[k] for p in before) for k in range(3)],
                  n_vertices=len(before), hand_moved=max(moved[i] for i in hand),
                  feet_moved=max(moved[i] for i in feet), hand_vertices=len(hand), feet_vertices=len(feet))
with open(out, "w") as f:
    json.dump(report, f)
