"""The example flap kind passes imfurn's conformance kit, as every third-party kind should.

Run from the example's folder after installing it (``pip install -e .``), or from the
repository with ``PYTHONPATH=examples/imfurn_flap``: ``pytest examples/imfurn_flap/tests``.
"""

import imfurn_flap

from imfurn.testing import KindPluginSuite


class TestFlapConformance(KindPluginSuite):
    kind = "flap"
    plugin = imfurn_flap
