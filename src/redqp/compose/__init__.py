"""The composition root: runs built from their configs, and the checks of a built run.

- :mod:`.factories` builds each limit type and method of :mod:`redqp.registry` from its config
  section;
- :mod:`.build` turns a validated :class:`~redqp.config.schema.RunConfig` into a plant, a
  controller model, a resolver, an inner loop, a trajectory and a start state, and runs it;
- :mod:`.checks` finds settings a built run accepts but that cannot work as intended.
"""
