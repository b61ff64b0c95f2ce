"""Render a simulated animation offscreen, frame by frame, to MP4 or GIF (one scene, vertices updated in place)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.core.errors import InputError
from workbench.core.model.parts import JAW_PARTS
from workbench.core.simulation.jaw import jaw_rotation
from workbench.render.pictures import build_scene, offscreen_plotter, snapshot, write_video


def render_frames(head, animation, view="front", size=(480, 480), frames=None, progress=None) -> list:
    """RGB images (H, W, 3) of the animation's frames (all, or the indices in ``frames``)."""
    index = range(len(animation.times)) if frames is None else list(frames)
    plotter = offscreen_plotter(size)
    images = []
    try:
        scene = build_scene(plotter, head)
        # Frame the camera once on the rest face, so the head does not jump between frames.
        scene.set_view(view)
        names = animation.muscle_names
        for n, k in enumerate(index):
            scene.set_skin_vertices(animation.skin[k])
            rot, t = jaw_rotation(head.jaw_hinge, float(animation.jaw[k]))
            for part in JAW_PARTS:
                if part in dict(scene.part_layers()):
                    scene.set_part_vertices(part, head.part(part).vertices @ rot.T + t)
            scene.set_contractions(dict(zip(names, animation.contraction[k])))
            images.append(snapshot(plotter))
            if progress is not None:
                progress((n + 1) / len(index), f"rendered frame {n + 1} of {len(index)}")
    finally:
        plotter.close()
    return images


def render_animation(head, animation, path, view="front", size=(480, 480), fps: float | None = None,
                     progress=None) -> Path:
    """The animation as a video (``.mp4``) or ``.gif``, at the animation's own frame rate by default."""
    path = Path(path)
    if path.suffix.lower() not in (".mp4", ".gif"):
        raise InputError(f"cannot write a video as {path.name}: use a .mp4 or .gif file name.")
    if fps is None:
        fps = 1.0 / float(np.diff(animation.times).mean()) if len(animation.times) > 1 else 10.0
    return write_video(render_frames(head, animation, view, size, progress=progress), path, fps)
