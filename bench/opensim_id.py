"""Time OpenSim's InverseDynamicsTool on subject01 walk1 (run by bench/inverse_dynamics.py).

Runs in the interpreter of a separate venv that has the opensim package; prints
one JSON line: seconds per run and frames per run.
"""

import json
import sys
import tempfile
import time
from pathlib import Path

import opensim as osim

RUNS = 5


def main() -> int:
    folder = Path(sys.argv[1])
    model = osim.Model(str(folder / 'OutputReference' / 'subject01_simbody.osim'))
    model.initSystem()
    with tempfile.TemporaryDirectory() as out:
        seconds = []
        for _ in range(RUNS):
            tool = osim.InverseDynamicsTool()
            tool.setModel(model)
            tool.setCoordinatesFileName(str(folder / 'subject01_walk1_ik.mot'))
            tool.setExternalLoadsFileName(str(folder / 'subject01_walk1_grf.xml'))
            tool.setStartTime(0.4)
            tool.setEndTime(1.6)
            tool.setLowpassCutoffFrequency(6.0)
            excluded = osim.ArrayStr()
            excluded.append('Muscles')
            tool.setExcludedForces(excluded)
            tool.setResultsDir(out)
            tool.setOutputGenForceFileName('id.sto')
            start = time.perf_counter()
            tool.run()
            seconds.append(time.perf_counter() - start)
        frames = osim.Storage(str(Path(out) / 'id.sto')).getSize()
    print(json.dumps({'seconds': min(seconds), 'frames': frames, 'version': osim.__version__}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
