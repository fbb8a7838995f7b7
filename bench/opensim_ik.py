"""Run OpenSim's InverseKinematicsTool on subject01 walk1, every model marker weighted 1.

Runs in the interpreter of a separate venv that has the opensim package (see
bench/inverse_dynamics.py); prints one JSON line: seconds, frames, and the
coordinates (rad, m) of every frame in the model's coordinate order.
"""

import json
import sys
import tempfile
import time
from pathlib import Path

import opensim as osim


def main() -> int:
    folder = Path(sys.argv[1])
    model = osim.Model(str(folder / 'OutputReference' / 'subject01_simbody.osim'))
    model.initSystem()
    tasks = osim.IKTaskSet()
    markers = model.getMarkerSet()
    for i in range(markers.getSize()):
        task = osim.IKMarkerTask()
        task.setName(markers.get(i).getName())
        task.setWeight(1.0)
        tasks.cloneAndAppend(task)
    with tempfile.TemporaryDirectory() as out:
        tool = osim.InverseKinematicsTool()
        tool.setModel(model)
        tool.set_IKTaskSet(tasks)
        tool.setMarkerDataFileName(str(folder / 'subject01_walk1.trc'))
        tool.setStartTime(0.0)
        tool.setEndTime(2.5)
        tool.setOutputMotionFileName(str(Path(out) / 'ik.mot'))
        tool.set_report_errors(False)
        start = time.perf_counter()
        tool.run()
        seconds = time.perf_counter() - start
        table = osim.TimeSeriesTable(str(Path(out) / 'ik.mot'))
        labels = list(table.getColumnLabels())
        coordinates = model.getCoordinateSet()
        columns = []
        for i in range(coordinates.getSize()):
            coordinate = coordinates.get(i)
            values = table.getDependentColumn(coordinate.getName()).to_numpy()
            if coordinate.getMotionType() == osim.Coordinate.Rotational:
                values = values * 3.141592653589793 / 180.0
            columns.append(values.tolist())
        print(
            json.dumps(
                {
                    'seconds': seconds,
                    'frames': table.getNumRows(),
                    'labels': labels,
                    'coordinates': [
                        coordinates.get(i).getName() for i in range(coordinates.getSize())
                    ],
                    'q': columns,
                }
            )
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
