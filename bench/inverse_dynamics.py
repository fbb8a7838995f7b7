"""Inverse dynamics of subject01 walk1: time per frame beside OpenSim's InverseDynamicsTool.

Prints, in one run: our whole tool (read, pad, filter, differentiate, RNEA) per
frame over the 73 frames of OpenSim's ID output, the RNEA alone per frame, and
OpenSim 4.6's InverseDynamicsTool on the same frames, run from the optional
bench venv (.venv-opensim, made by `make bench`; skipped when absent). Then the
largest difference per coordinate to OpenSim's outputs. Targets: the tool >= 100 x
OpenSim's per frame; the ID as the node calls it, a frame at a time, <= 30 us.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from kinestream.core.capture.opensim_files import read_table, read_trc
from kinestream.core.gait.dynamics import BodyLoad, inverse_dynamics
from kinestream.core.gait.id_tool import run_inverse_dynamics, smoothed_trajectory
from kinestream.core.gait.kinematics import InverseKinematics
from kinestream.core.model.external_loads import body_loads, read_external_loads
from kinestream.core.model.multibody import Multibody, build_multibody
from kinestream.core.model.osim import read_osim

ROOT = Path(__file__).parents[1]
DATA = Path(os.environ.get('KINESTREAM_DATA', ROOT.parent / 'shared' / 'data')) / 'opensim'
FOLDER = DATA / 'gait2392_id'
OPENSIM_PYTHON = Path(
    os.environ.get('KINESTREAM_OPENSIM_PYTHON', ROOT / '.venv-opensim' / 'bin' / 'python')
)
REPEAT = 50
NODE_TARGET = 30e-6  # s per frame, the ID node's budget


def best_of(function, repeat: int = REPEAT) -> float:  # noqa: ANN001
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def opensim_run(script: str, folder: Path = FOLDER, *extra: Path) -> dict[str, object] | None:
    """Run a bench script in the OpenSim venv on ``folder`` (and ``extra`` arguments).

    Its JSON line, None without OpenSim.
    """
    if not OPENSIM_PYTHON.exists():
        return None
    result = subprocess.run(
        [str(OPENSIM_PYTHON), str(ROOT / 'bench' / script), str(folder), *map(str, extra)],
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    if result.returncode:
        print(f'OpenSim run failed: {result.stderr[-500:]}')
        return None
    return json.loads(result.stdout.strip().splitlines()[-1])


def node_section(
    multibody: Multibody, q: np.ndarray, u: np.ndarray, udot: np.ndarray, applied: list[BodyLoad]
) -> None:
    """Inverse dynamics as the ID node calls it, a frame at a time with its data kept."""
    data = multibody.model.createData()
    per_frame = [
        [BodyLoad(b.body, b.force[[i]], b.point[[i]], b.torque[[i]]) for b in applied]
        for i in range(len(q))
    ]

    def node() -> None:
        for i, loads in enumerate(per_frame):
            inverse_dynamics(multibody, q[[i]], u[[i]], udot[[i]], loads, data=data)

    seconds = best_of(node) / len(q)
    print(
        f'kinestream ID frame by frame, as the node:       {seconds * 1e6:8.1f} us/frame '
        f'(target <= {NODE_TARGET * 1e6:g} us: {"met" if seconds <= NODE_TARGET else "NOT met"})'
    )


def main() -> int:
    multibody = build_multibody(read_osim(FOLDER / 'OutputReference' / 'subject01_simbody.osim'))
    loads = read_external_loads(FOLDER / 'subject01_walk1_grf.xml')

    def tool() -> tuple[np.ndarray, np.ndarray]:
        return run_inverse_dynamics(
            multibody, read_table(FOLDER / 'subject01_walk1_ik.mot'), loads, start=0.4, end=1.6
        )

    times, tau = tool()
    frames = len(times)
    tool_s = best_of(tool)
    trajectory = smoothed_trajectory(multibody, read_table(FOLDER / 'subject01_walk1_ik.mot'))
    keep = (trajectory.times >= 0.4 - 1e-9) & (trajectory.times <= 1.6 + 1e-9)
    q, u, udot = trajectory.q[keep], trajectory.u[keep], trajectory.udot[keep]
    applied = body_loads(loads, multibody, q, trajectory.times[keep])
    rnea_s = best_of(lambda: inverse_dynamics(multibody, q, u, udot, applied))
    print(
        f'subject01 walk1, {frames} frames, {multibody.nq} coordinates '
        f'({multibody.model.nv} Pinocchio dofs)'
    )
    print(
        f'kinestream ID tool (filter + derivatives + RNEA): {tool_s / frames * 1e6:8.1f} us/frame'
    )
    print(
        f'kinestream RNEA with GRF alone:                   {rnea_s / frames * 1e6:8.1f} us/frame'
    )
    node_section(multibody, q, u, udot, applied)
    opensim = opensim_run('opensim_id.py')
    if opensim is None:
        print(
            f'OpenSim: not run ({OPENSIM_PYTHON} absent; '
            '`make bench` makes it with pip install opensim)'
        )
    else:
        per_frame = float(opensim['seconds']) / int(opensim['frames'])
        print(
            f'OpenSim {opensim["version"]} InverseDynamicsTool:'
            f'         {per_frame * 1e6:8.1f} us/frame'
        )
        tools = per_frame / (tool_s / frames)
        print(
            f'speed-up, tool vs tool: {tools:6.0f} x (target >= 100 x: '
            f'{"met" if tools >= 100 else "NOT met"});  RNEA vs tool: '
            f'{per_frame / (rnea_s / frames):6.0f} x'
        )
    osim = read_osim(FOLDER / 'OutputReference' / 'subject01_simbody.osim')
    _, _, markers = read_trc(FOLDER / 'subject01_walk1.trc')
    ik = InverseKinematics(multibody, list(osim.markers), markers.labels)
    start = ik.solve(markers.positions[:1], np.array([c.default for c in osim.coordinates])).q[0]
    ik_s = best_of(lambda: ik.solve(markers.positions, start), repeat=3)
    result = ik.solve(markers.positions, start)
    print(
        f'kinestream IK, {len(ik.used)} markers, {multibody.nq} coordinates: '
        f'{ik_s / len(markers.positions) * 1e3:6.2f} ms/frame '
        f'({result.iterations.mean():.1f} iterations; target <= 0.3 ms: '
        f'{"met" if ik_s / len(markers.positions) <= 0.3e-3 else "NOT met"})'
    )
    reference = opensim_run('opensim_ik.py')
    if reference is not None:
        frames = int(reference['frames'])
        per_frame = float(reference['seconds']) / frames * 1e3
        print(f'OpenSim IK tool, same markers, weights 1:   {per_frame:6.2f} ms/frame')
        theirs = np.array(reference['q']).T
        names = list(reference['coordinates'])
        order = [names.index(c) for c in multibody.coordinates]
        error = result.q - theirs[:, order]
        error[:, multibody.rotational] = np.rad2deg(error[:, multibody.rotational])
        error[:, ~multibody.rotational] *= 1e3
        rms = np.sqrt(np.mean(error**2, axis=0))
        worst = np.argsort(rms)[::-1][:6]
        print(
            '  kinestream vs OpenSim IK, same weights, RMS (deg; mm for translations): '
            + ', '.join(f'{multibody.coordinates[i]} {rms[i]:.3f}' for i in worst)
        )
    print('\nlargest difference per coordinate (N m; N for pelvis translations):')
    references = {
        'OpenSim 4.6': read_table(DATA / 'opensim_run_inverse_dynamics.sto'),
        'reference 2017': read_table(
            FOLDER / 'OutputReference' / 'ResultsInverseDynamics' / 'InverseDynamicsOutput.sto'
        ),
    }
    print(f'{"coordinate":<20}' + ''.join(f'{k:>16}' for k in references) + f'{"rms 2017":>12}')
    for i, name in enumerate(multibody.coordinates):
        column = f'{name}_moment' if multibody.rotational[i] else f'{name}_force'
        errors = [tau[:, i] - table.column(column) for table in references.values()]
        print(
            f'{name:<20}'
            + ''.join(f'{np.abs(e).max():16.4f}' for e in errors)
            + f'{np.sqrt(np.mean(errors[1] ** 2)):12.4f}'
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
