"""Run inside Blender's Python (bpy): import a foamfx export and report what Blender sees, as JSON.

    .venv-blender/bin/python tests/blender_report.py ROOT.usda REPORT.json FRAME [FRAME ...]

No assertions here: tests/test_blender.py compares the report with the caches. For each frame:
the objects (type, parent), every point cloud's point count and attributes (name, type, values),
the instances the depsgraph draws, each camera's lens, sensor and world matrix, each volume's grids;
then one Cycles render (CPU, tiny, few samples, transparent film) through the exported camera at
the first frame, whose alpha channel is reported row by row from the top.
"""

import json
import sys

import bpy


def _values(attribute):
    data = attribute.data
    if attribute.data_type in ("FLOAT_VECTOR",):
        return [list(v.vector) for v in data]
    if attribute.data_type in ("QUATERNION",):
        return [list(v.value) for v in data]
    if hasattr(data[0] if len(data) else None, "value"):
        return [v.value for v in data]
    return []


def frame_report(scene, frame):
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    objects = {}
    for ob in scene.objects:
        entry = {"type": ob.type, "parent": ob.parent.name if ob.parent else None,
                 "matrix_world": [list(row) for row in ob.matrix_world]}
        if ob.type == "POINTCLOUD":
            # a Points prim: the evaluated cloud (a cache modifier plays the frames); an instancer:
            # the imported cloud, whose evaluated geometry is the instances instead
            instancer = any(m.type == "NODES" for m in ob.modifiers)
            data = ob.data if instancer else ob.evaluated_get(depsgraph).data
            entry["points"] = len(data.points)
            entry["attributes"] = {a.name: {"type": a.data_type, "domain": a.domain, "values": _values(a)}
                                   for a in data.attributes if not a.name.startswith(".")}
            entry["modifiers"] = [m.type for m in ob.modifiers]
        elif ob.type == "CAMERA":
            cam = ob.data
            entry.update(lens=cam.lens, sensor_width=cam.sensor_width, sensor_height=cam.sensor_height,
                         sensor_fit=cam.sensor_fit, clip=[cam.clip_start, cam.clip_end], camera_type=cam.type)
        elif ob.type == "VOLUME":
            vol = ob.data
            vol.grids.load()
            entry["grids"] = sorted(g.name for g in vol.grids)
            entry["filepath"] = bpy.path.abspath(vol.filepath)
            entry["is_sequence"] = vol.is_sequence
        objects[ob.name] = entry
    instances = {}
    for inst in depsgraph.object_instances:
        if inst.is_instance:
            key = inst.parent.original.name if inst.parent else "?"
            instances[key] = instances.get(key, 0) + 1
    return {"objects": objects, "instances": instances}


def render_alpha(scene, frame, camera_name, size, path):
    scene.frame_set(frame)
    scene.camera = bpy.data.objects[camera_name]
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 4
    scene.cycles.use_denoising = False
    scene.render.film_transparent = True
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(path)
    w, h = image.size
    pixels = list(image.pixels)
    alpha = [[pixels[4 * (y * w + x) + 3] for x in range(w)] for y in range(h)]
    return {"size": [w, h], "alpha_top_down": alpha[::-1], "path": path}


def main(argv):
    root, report_path, camera_name, width, height, *frames = argv
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.wm.usd_import(filepath=root)
    scene = bpy.context.scene
    report = {"blender": bpy.app.version_string, "import": list(result),
              "frames": {str(f): frame_report(scene, int(f)) for f in frames}}
    report["render"] = render_alpha(scene, int(frames[0]), camera_name, (int(width), int(height)),
                                    report_path + ".png")
    with open(report_path, "w") as f:
        json.dump(report, f)


if __name__ == "__main__":
    main(sys.argv[1:])
