"""Crash-energy elements on the same element protocol as the draft gears (``buffers.base``); found by
``consists/registry.py`` as the draft gears are."""
