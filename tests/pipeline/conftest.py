"""Fixtures for pipeline tests: synthetic tabletop frames from the project's renderer."""

from __future__ import annotations

import pytest
import trimesh


def _primitive_scene():
    from recordings.synthetic import place_on_table

    bottle = trimesh.creation.cylinder(radius=0.035, height=0.22)
    bottle.apply_translation((0, 0, 0.11))
    bowl = trimesh.creation.cylinder(radius=0.08, height=0.06)
    bowl.apply_translation((0, 0, 0.03))
    box = trimesh.creation.box((0.12, 0.08, 0.10))
    box.apply_translation((0, 0, 0.05))
    return place_on_table([("bottle", bottle), ("bowl", bowl), ("box", box)], seed=3)


@pytest.fixture(scope="session")
def primitive_frames():
    """Two noiseless 320x240 frames of three primitives on the synthetic table."""
    from recordings.synthetic import render_tabletop

    return render_tabletop(_primitive_scene(), n_frames=2, width=320, height=240, noise=False)
