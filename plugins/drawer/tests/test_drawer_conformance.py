"""The drawer plugin passes imfurn's conformance kit."""

import imfurn_drawer

from imfurn.testing import KindPluginSuite


class TestDrawerConformance(KindPluginSuite):
    kind = "drawer"
    plugin = imfurn_drawer
