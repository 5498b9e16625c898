"""MuJoCo worlds that generate labelled RGB-D data sets (the simulated side of SA-Net).

One generator core (:mod:`sanet.sim.generator`) runs any world that implements the
small :class:`sanet.sim.world.World` protocol; the patrol hallway
(:mod:`sanet.sim.patrol`) and the manipulation workcell (:mod:`sanet.sim.manipulation`)
are the two such worlds; :mod:`sanet.sim.presets` names world configs (``lab_hallway``).

Importing this package changes nothing in the process: the OpenGL backend is chosen
where rendering starts (:func:`sanet.sim.render.gl_context_class`: ``MUJOCO_GL``, set to
``egl`` there if unset).
"""
