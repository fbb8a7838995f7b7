"""Time OpenSim's StaticOptimization on gait2392's SO trial (run by bench/static_optimization.py).

Runs in the interpreter of a separate venv that has the opensim package, in
the SO folder (the external loads name their data file relatively); prints one
JSON line: seconds per run and frames solved per run.
"""

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import opensim as osim

SETUP = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <AnalyzeTool name="bench">
    <model_file>{folder}/subject01_simbody_adjusted_StaticOp.osim</model_file>
    <replace_force_set>false</replace_force_set>
    <force_set_files>{folder}/gait2392_SO_weak_Residual_Actuators.xml</force_set_files>
    <results_directory>{out}</results_directory>
    <initial_time>0.5</initial_time>
    <final_time>1.999</final_time>
    <AnalysisSet name="Analyses">
      <objects>
        <StaticOptimization name="StaticOptimization">
          <on>true</on>
          <start_time>0.5</start_time>
          <end_time>1.999</end_time>
          <step_interval>10</step_interval>
          <use_model_force_set>true</use_model_force_set>
          <activation_exponent>2</activation_exponent>
          <use_muscle_physiology>true</use_muscle_physiology>
        </StaticOptimization>
      </objects>
    </AnalysisSet>
    <external_loads_file>{folder}/foot_floor_loads.xml</external_loads_file>
    <coordinates_file>{folder}/subject01_walk1_Kinematics.sto</coordinates_file>
    <lowpass_cutoff_frequency_for_coordinates>-1</lowpass_cutoff_frequency_for_coordinates>
  </AnalyzeTool>
</OpenSimDocument>
"""


def main() -> int:
    folder = Path(sys.argv[1])
    os.chdir(folder)
    with tempfile.TemporaryDirectory() as out:
        setup = Path(out) / 'setup.xml'
        setup.write_text(SETUP.format(folder=folder, out=out), encoding='utf-8')
        tool = osim.AnalyzeTool(str(setup))
        start = time.perf_counter()
        tool.run()
        seconds = time.perf_counter() - start
        forces = next(Path(out).glob('*StaticOptimization_force.sto'))
        frames = osim.Storage(str(forces)).getSize()
    print(json.dumps({'seconds': seconds, 'frames': frames, 'version': osim.__version__}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
