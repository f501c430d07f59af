"""Test set-up: the OpenGL backend of the rendering tests, chosen before any test module imports MuJoCo."""

from redqp.render.backend import choose_backend

choose_backend()
