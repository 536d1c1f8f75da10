"""The rotating_door plugin passes imfurn's conformance kit."""

import imfurn_rotating_door

from imfurn.testing import KindPluginSuite


class TestRotatingDoorConformance(KindPluginSuite):
    kind = "rotating_door"
    plugin = imfurn_rotating_door
