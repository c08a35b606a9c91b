"""Text in the Meshcat view: the simulated time of the live viewer.

Meshcat 0.3.2's browser side draws a ``_text`` texture (one line of text centred on a
256 x 256 px canvas) but its Python side has neither that texture's class nor a plane to put
it on; :class:`Plane` and :class:`OnTopMesh` fill the gap, and :func:`text_object` builds the
object. The live viewer attaches it to the camera so that it stays in view.

This module imports Meshcat at import time; import it inside functions.
"""

from __future__ import annotations

import meshcat.geometry as mg

__all__ = ["OnTopMesh", "Plane", "text_object"]


class Plane(mg.Geometry):
    """three.js ``PlaneGeometry``: a ``width_m`` x ``height_m`` [m] rectangle in its x-y plane."""

    def __init__(self, width_m: float, height_m: float) -> None:
        super().__init__()
        self.width_m, self.height_m = float(width_m), float(height_m)

    def lower(self, _object_data):
        return {
            "uuid": self.uuid,
            "type": "PlaneGeometry",
            "width": self.width_m,
            "height": self.height_m,
            "widthSegments": 1,
            "heightSegments": 1,
        }


class OnTopMesh(mg.Mesh):
    """A mesh drawn after the rest of the scene (with a material that ignores depth, it is
    never hidden behind the vehicle)."""

    def lower(self):
        data = super().lower()
        data["object"]["renderOrder"] = 1000
        return data


def text_object(text: str, size_m: float, font_px: int = 36) -> OnTopMesh:
    """A ``size_m`` x ``size_m`` [m] transparent square showing ``text`` in black on one
    line through its middle (``font_px`` of its 256 px canvas; Meshcat shrinks the font when
    the line is wider than the canvas)."""
    texture = mg.GenericTexture(
        {"type": "_text", "text": str(text), "font_size": int(font_px), "font_face": "sans-serif"}
    )
    material = mg.MeshBasicMaterial(
        color=0xFFFFFF, map=texture, transparent=True, depthTest=False, depthWrite=False
    )
    return OnTopMesh(Plane(size_m, size_m), material)
