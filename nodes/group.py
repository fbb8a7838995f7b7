"""Several nodes of a graph in one process, spun by one executor.

``python -m kinestream.nodes.group MODULE... --ros-args --params-file FILE``
runs the node of each module ``kinestream.nodes.<MODULE>`` (as its ``RUN``
says: :class:`kinestream.nodes.spin.NodeRun`) in this process, on one
EventsExecutor, until SIGINT, SIGTERM or one of them is done; FILE gives
each node its parameters under its node name. Messages between them stay in
the process (Fast DDS's intra-process delivery), but they share one
interpreter: what they compute takes turns on one core.
"""

from __future__ import annotations

import importlib
import sys

from kinestream.nodes.spin import NodeRun, run_nodes

ROS_ARGS = '--ros-args'


def main(argv: list[str] | None = None) -> int:
    """Run the nodes named before ``--ros-args``; 2 without any, 1 for an unknown one."""
    argv = sys.argv[1:] if argv is None else argv
    split = argv.index(ROS_ARGS) if ROS_ARGS in argv else len(argv)
    modules, ros_args = argv[:split], argv[split:]
    if not modules:
        print(f'usage: python -m kinestream.nodes.group MODULE... {ROS_ARGS} ...', file=sys.stderr)
        return 2
    runs = []
    for module in modules:
        run = getattr(_module(module), 'RUN', None)
        if not isinstance(run, NodeRun):
            print(f'group: {module}: not a node module of kinestream.nodes', file=sys.stderr)
            return 1
        runs.append(run)
    return run_nodes(runs, ros_args)


def _module(name: str) -> object:
    module = f'kinestream.nodes.{name}'
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name != module:  # the module is there, one of its imports is not
            raise
        return None


if __name__ == '__main__':
    sys.exit(main())
