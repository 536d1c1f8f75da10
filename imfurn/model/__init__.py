"""The model stage: from what the robot recorded to the IM-model (paper section III).

In: a hand track (``(N, 3)`` positions, optionally orientations and the gripper) or a
:class:`~imfurn.io.session.TeachSession`.  Out: an :class:`~imfurn.models.Articulation` or an
:class:`~imfurn.models.IMModel` in the furniture frame.

- :mod:`~imfurn.model.segmentation`: the five phases of the paper's Fig. 5;
- :mod:`~imfurn.model.analysis`: track validation, every kind's fit, selection by BIC
  (``fit_track``, ``analyse_track``);
- :mod:`~imfurn.model.build`: session -> hand trajectory -> IM-model (``build_model``);
- :mod:`~imfurn.model.urdf`: the IM-model's furniture as URDF.
"""
