"""core/io/gltf.GlbBuilder, the one GLB writer (meshes and age-series exports, simulation animations): what it
writes, our own glTF reader reads back in metres, whichever way the positions are stored."""
import numpy as np
import pytest

from workbench.core.io.gltf import GlbBuilder, read_gltf


@pytest.mark.parametrize("in_metres", [True, False])
def test_a_written_mesh_reads_back_in_metres(tmp_path, in_metres):
    v = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 50.0, 0.0], [0.0, 0.0, 25.0]])
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1]])
    glb = GlbBuilder()
    glb.add_mesh("tet", v, f, targets_mm=[v + 1.0], target_names=["up"], in_metres=in_metres)
    back = read_gltf(glb.write(tmp_path / "tet.glb"))
    assert np.array_equal(back.faces, f) and np.allclose(back.vertices, v / 1000.0, atol=1e-9)
    acc = glb.doc["accessors"][glb.doc["meshes"][0]["primitives"][0]["targets"][0]["POSITION"]]
    assert acc["min"] == acc["max"] == [float(np.float32(1.0 / (1000.0 if in_metres else 1.0)))] * 3  # offsets
    assert glb.doc["meshes"][0]["extras"] == {"targetNames": ["up"]}


def test_a_weight_animation_keys_every_target():
    glb = GlbBuilder()
    node = glb.add_mesh("tri", np.eye(3), [[0, 1, 2]], targets_mm=[np.eye(3) * 2], in_metres=False)
    glb.animate_weights(node, np.array([0.0, 0.5]), np.array([[0.0], [1.0]]), "play")
    anim = glb.doc["animations"][0]
    times = glb.doc["accessors"][anim["samplers"][0]["input"]]
    assert anim["channels"][0]["target"] == {"node": node, "path": "weights"}
    assert times["min"] == [0.0] and times["max"] == [0.5] and times["count"] == 2
    assert "target" not in glb.doc["bufferViews"][times["bufferView"]]      # animation data is no vertex buffer
