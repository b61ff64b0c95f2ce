"""Drawing heads: scenes for any pyvista plotter (scene), standard views (views), the paper's §4.4 skin shader
(skin_maps, skin_shader; GLSL in resources/shaders), offscreen pictures and videos (pictures, animation).

render imports core only (never Qt): the GUI embeds ``scene.HeadScene`` in a pyvistaqt ``QtInteractor``.
"""
