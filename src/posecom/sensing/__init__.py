"""The robot's senses between the arm and the estimator: the tactile skin and its noise.

:mod:`~posecom.sensing.skin` turns a configuration touching a surface into :class:`Contacts`
(points, outward normals n, tangents t along the wrap, paper footnote 1) and
:func:`arm_points` (the backbone, the robot's proprioception), :func:`swept_points` (the space
a wrap's configurations passed through); :func:`positively_spans` is the complete-wrap test.
:mod:`~posecom.sensing.noise` is a noisy skin between robot and estimator:
:func:`perturb_observation` moves contact points and turns normals, seeded by
:func:`noise_rng`. Simulator side: the estimator sees none of this but the observations.
"""

from .noise import noise_rng, perturb_contacts, perturb_observation
from .skin import (
    Contacts,
    arm_points,
    contacts_from_taxels,
    distinct_contacts,
    positively_spans,
    swept_points,
)

__all__ = ["Contacts", "arm_points", "contacts_from_taxels", "distinct_contacts", "noise_rng",
           "perturb_contacts", "perturb_observation", "positively_spans", "swept_points"]
