"""Files in and out: atomic writes, units, meshes, glTF, landmark files, head files, the reader/writer registry."""
