"""The sliding_door plugin passes imfurn's conformance kit."""

import imfurn_sliding_door

from imfurn.testing import KindPluginSuite


class TestSlidingDoorConformance(KindPluginSuite):
    kind = "sliding_door"
    plugin = imfurn_sliding_door
