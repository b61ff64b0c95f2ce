"""Drawing heads: scenes for any pyvista plotter (scene), standard views (views), the paper's §4.4 skin shader
(skin_maps, skin_shader; GLSL in resources/shaders), offscreen pictures and videos (pictures, animation).

render imports core only (never Qt): the GUI embeds ``scene.HeadScene`` in a pyvistaqt ``QtInteractor``.
"""
import os

# Without a display VTK tries X first and prints "bad X server connection" before falling back to EGL: go
# straight to EGL (offscreen pictures, reports, videos). With a display (the workbench, Xvfb) nothing changes.
if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
