"""Run OpenSim's InverseKinematicsTool on subject01 walk1.

    opensim_ik.py FOLDER            every model marker weighted 1, 0-2.5 s
    opensim_ik.py FOLDER SETUP      the setup file's tasks, weights and time range

Runs in the interpreter of a separate venv that has the opensim package (see
bench/inverse_dynamics.py); the model is FOLDER/OutputReference/subject01_simbody.osim
either way. Prints one JSON line: OpenSim's version, seconds, frames, times,
and the coordinates (rad, m) of every frame in the model's coordinate order.
"""

import json
import sys
import tempfile
import time
from pathlib import Path

import opensim as osim


def equal_weights_tool(folder: Path, model: osim.Model) -> osim.InverseKinematicsTool:
    tasks = osim.IKTaskSet()
    markers = model.getMarkerSet()
    for i in range(markers.getSize()):
        task = osim.IKMarkerTask()
        task.setName(markers.get(i).getName())
        task.setWeight(1.0)
        tasks.cloneAndAppend(task)
    tool = osim.InverseKinematicsTool()
    tool.set_IKTaskSet(tasks)
    tool.setMarkerDataFileName(str(folder / 'subject01_walk1.trc'))
    tool.setStartTime(0.0)
    tool.setEndTime(2.5)
    return tool


def main() -> int:
    folder = Path(sys.argv[1])
    model = osim.Model(str(folder / 'OutputReference' / 'subject01_simbody.osim'))
    model.initSystem()
    if len(sys.argv) > 2:
        setup = Path(sys.argv[2]).resolve()
        tool = osim.InverseKinematicsTool(str(setup), False)
        tool.setMarkerDataFileName(str(setup.parent / tool.getMarkerDataFileName()))
    else:
        tool = equal_weights_tool(folder, model)
    with tempfile.TemporaryDirectory() as out:
        tool.setModel(model)
        tool.setOutputMotionFileName(str(Path(out) / 'ik.mot'))
        tool.setResultsDir(out)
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
                    'version': osim.GetVersion(),
                    'seconds': seconds,
                    'frames': table.getNumRows(),
                    'times': list(table.getIndependentColumn()),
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
