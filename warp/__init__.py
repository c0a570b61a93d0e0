"""Shape warping: CPD, category models, joint shape+pose fits, interaction points."""

from warp.errors import WarpError
from warp.results import Grasp, Placement, ShapeFit

__all__ = ["Grasp", "Placement", "ShapeFit", "WarpError"]
