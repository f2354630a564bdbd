"""Draft gears, buffers and couplers: elements behind one protocol (``buffers.base``).

One file per model; ``consists/registry.py`` finds the models by scanning this package, so a new model
file needs no list to be edited and importing this package loads nothing else.
"""
