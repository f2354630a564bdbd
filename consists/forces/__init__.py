"""External forces on the vehicles (docs/physics.md §4): one module per force, each a
:class:`consists.system.ExternalForce`. ``schema.py`` is the ``[forces]`` scenario section,
``assemble.py`` turns a validated scenario into the list of forces the train system integrates.
"""
