"""Regenerate the example hand tracks shipped in examples/tracks/ (seeded, reproducible).

python examples/make_tracks.py
"""

from pathlib import Path

import numpy as np

from imfurn.io.tracks import write_track
from imfurn.sim.synthetic import synthetic_track

HERE = Path(__file__).parent / "tracks"

if __name__ == "__main__":
    HERE.mkdir(exist_ok=True)
    for kind, seed in (("drawer", 3), ("sliding_door", 4), ("rotating_door", 5)):
        st = synthetic_track(kind, np.random.default_rng(seed))
        write_track(
            HERE / f"{kind}.csv", st.positions, times=st.times, orientations=st.orientations
        )
        print(kind, len(st.positions), "samples")
