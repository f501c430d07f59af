"""Videos and an interactive viewer of recorded runs, replayed from their traces on their own models.

:mod:`~redqp.render.replay` reads a run (its trace and its arm rebuilt from its config),
:mod:`~redqp.render.scene` adds what the model does not hold (paths, tool frames, a backdrop) and
frames the default camera, :mod:`~redqp.render.video` renders, tiles, labels and encodes the
frames, :mod:`~redqp.render.viewer` replays a run in MuJoCo's viewer, and
:mod:`~redqp.render.backend` chooses the OpenGL backend.
"""
