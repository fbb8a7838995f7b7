"""kinestream: one command for the graphs, the offline tools and the files.

    kinestream replay | record | play | gait | ride | ride-optimize | music-build | report |
               info | export

Each subcommand has its own --help (``ride`` takes its profile JSON as
``--profile``). Every one also takes ``--params FILE``, a
ROS 2 parameter YAML file (``node: {ros__parameters: {name: value}}``, any
node names, or a plain mapping): its entries stand for the subcommand's
options of the same names (``first_frame`` for ``--first-frame``), and
options given on the command line win over them. Errors name the file and
field at fault; long offline work shows a progress bar.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import yaml

from kinestream.core.errors import KinestreamError
from kinestream.core.graph import RECORDER

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence

CLOSE_TIMEOUT = 30.0  # s a recorder interrupted may take to close its bag
# the graphs: the launch scripts, whose options each subcommand takes as they are
SCRIPTS = {
    'replay': ('replay_c3d', 'replay a capture (C3D, .trc) as topics, and record it'),
    'play': ('play_bag', 'play a recording back onto its topics'),
    'gait': ('gait_pipeline', 'kinematics, dynamics and muscles from a capture'),
    'ride': ('ride', 'replay the WINX ride and judge its seat accelerations'),
}


SCALARS = (bool, int, float, str)  # what a parameter (or each item of a list) may be


@dataclass(frozen=True, slots=True)
class Entry:
    """An entry of a parameter file and the command-line options it stands for."""

    path: str
    key: str
    options: tuple[str, ...]  # the flag, then its values

    @property
    def flag(self) -> str:
        """``--name`` of the option."""
        return self.options[0]


def parameters_file(path: str) -> dict[str, Any]:
    """The parameters of a ROS 2 parameter YAML file, merged over its nodes.

    Raises:
        KinestreamError: unreadable YAML, not a mapping of parameters, or a
            value that is neither a number, a string, a boolean nor a list of
            them (the file and key named).

    """
    try:
        document = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as err:
        msg = f'{path}: cannot read the parameters: {err}'
        raise KinestreamError(msg) from err
    if not isinstance(document, dict):
        msg = f'{path}: expected a mapping of parameters (node: {{ros__parameters: ...}})'
        raise KinestreamError(msg)
    values: dict[str, Any] = {}
    for key, value in document.items():
        if isinstance(value, dict) and 'ros__parameters' in value:
            inner = value['ros__parameters']
            if not isinstance(inner, dict):
                msg = f'{path}: {key}.ros__parameters: expected a mapping'
                raise KinestreamError(msg)
            values |= inner
        else:
            values[key] = value
    for key, value in values.items():
        items = value if isinstance(value, list) else [value]
        if value is not None and not all(isinstance(item, SCALARS) for item in items):
            msg = (
                f'{path}: {key}: {value!r} is not a parameter value (a number, a string, '
                'true or false, or a list of them)'
            )
            raise KinestreamError(msg)
    return values


def as_options(name: object, value: object) -> tuple[str, ...]:
    """The command-line options of one parameter: ``--name value`` (lists: several values).

    True is the bare flag; false and null give nothing.
    """
    flag = '--' + str(name).replace('_', '-')
    if value is True:
        return (flag,)
    if value is False or value is None:
        return ()
    if isinstance(value, list):
        return (flag, *(str(v) for v in value))
    return (flag, str(value))


def expand_parameters(argv: Sequence[str]) -> tuple[list[str], list[Entry]]:
    """``argv`` with each ``--params FILE`` replaced by the options it stands for, first.

    An entry whose option the command line gives too is left out: the command
    line wins. Returns the command line and the entries it holds.
    """
    argv = list(argv)
    entries: list[Entry] = []
    rest: list[str] = []
    k = 0
    while k < len(argv):
        if argv[k] == '--params' and k + 1 < len(argv):
            path, k = argv[k + 1], k + 2
        elif argv[k].startswith('--params='):
            path, k = argv[k].partition('=')[2], k + 1
        else:
            rest.append(argv[k])
            k += 1
            continue
        entries += [
            Entry(path=path, key=str(key), options=options)
            for key, value in parameters_file(path).items()
            if (options := as_options(key, value))
        ]
    given = {token.partition('=')[0] for token in rest if token.startswith('--')}
    entries = [entry for entry in entries if entry.flag not in given]
    return [option for entry in entries for option in entry.options] + rest, entries


def file_error(message: str, entries: Sequence[Entry], command: str) -> str | None:
    """An option parser's error ``message`` about an option of ``entries``, naming its file and key.

    None when the options at fault are not a file's (the command line's, or a
    script's own check).
    """
    if message.startswith('argument '):
        names, _, reason = message.removeprefix('argument ').partition(': ')
        flags = set(names.split('/'))
        entry = next((e for e in entries if e.flag in flags), None)
        return None if entry is None else f'{entry.path}: {entry.key}: {reason}'
    if message.startswith('unrecognized arguments: '):
        tokens = message.removeprefix('unrecognized arguments: ').split(' ')
        for entry in entries:
            if entry.flag in tokens:
                return f'{entry.path}: {entry.key}: not an option of kinestream {command}'
            extra = [t for t in entry.options[1:] if t in tokens]
            if extra:
                return (
                    f'{entry.path}: {entry.key}: {", ".join(extra)}: a value too many for '
                    f'{entry.flag} (most options take one, a flag true or false)'
                )
    return None


@contextlib.contextmanager
def errors_naming_files(entries: Sequence[Entry], command: str) -> Iterator[None]:
    """Meanwhile, an option error about a parameter file's entry is a KinestreamError naming it.

    Every subcommand parses its options with argparse, whose errors say the
    option (``--duration``) but not where it came from: its parsers' ``error``
    is diverted, only for the options of ``entries``, for the while.
    """
    original = argparse.ArgumentParser.error

    def error(self: argparse.ArgumentParser, message: str) -> NoReturn:
        named = file_error(message, entries, command)
        if named is None:
            original(self, message)
        raise KinestreamError(named)

    argparse.ArgumentParser.error = error  # type: ignore[method-assign]
    try:
        yield
    finally:
        argparse.ArgumentParser.error = original  # type: ignore[method-assign]


def run_script(module: str, argv: list[str]) -> int:
    """A launch script's main with ``argv``."""
    import importlib  # noqa: PLC0415 - each script only when its subcommand runs

    main: Callable[[list[str]], int] = importlib.import_module(f'kinestream.launch.{module}').main
    return main(argv)


def record(argv: list[str]) -> int:
    """``kinestream record``: record live topics until Ctrl-C (or --duration)."""
    from kinestream.core.bag.summary import bag_summary  # noqa: PLC0415
    from kinestream.launch.processes import NodeProcesses  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog='kinestream record', description=record.__doc__)
    parser.add_argument('--output', required=True, help='the new bag directory')
    parser.add_argument('--topics', nargs='*', default=[], help='topics (default: every one)')
    parser.add_argument('--duration', type=float, default=0.0, help='s (0: until Ctrl-C)')
    parser.add_argument('--max-bag-size', type=int, default=0, help='bytes per MCAP file')
    args = parser.parse_args(argv)
    if Path(args.output).exists():
        parser.error(f'--output {args.output}: exists already (a recording is never overwritten)')
    parameters: dict[str, object] = {'output': args.output, 'max_bag_size': args.max_bag_size}
    if args.topics:
        parameters['topics'] = args.topics
    with NodeProcesses() as graph:
        process = graph.start(RECORDER.process, parameters)
        deadline = time.monotonic() + args.duration if args.duration > 0 else None
        try:
            while process.poll() is None and (deadline is None or time.monotonic() < deadline):
                time.sleep(0.1)
        except KeyboardInterrupt:
            # the terminal's Ctrl-C reached the recorder too: let it close its bag, no second signal
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(timeout=CLOSE_TIMEOUT)
        code = graph.stop(RECORDER.process) if process.poll() is None else process.returncode
    if Path(args.output).is_dir():
        print(bag_summary(args.output))
    return 0 if code in {0, -signal.SIGINT, -signal.SIGTERM} else code


def ride_optimize(argv: list[str]) -> int:
    """``kinestream ride-optimize``: the WINX profile by differential evolution."""
    from tqdm import tqdm  # noqa: PLC0415

    from kinestream.core.ride.fitness import envelope_fitness, source_fitness  # noqa: PLC0415
    from kinestream.core.ride.optimization import optimize  # noqa: PLC0415
    from kinestream.core.ride.parameters import PROFILE_PARAMETERS, load_winx  # noqa: PLC0415
    from kinestream.launch.ride import default_ride  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog='kinestream ride-optimize', description=__doc__)
    parser.add_argument('--ride', default=default_ride(), help='winx_ride.json')
    parser.add_argument(
        '--criterion',
        choices=('envelope', 'source'),
        default='envelope',
        help="safety by the full envelope (default) or the source's 1.5 s limits",
    )
    parser.add_argument('--generations', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--workers', type=int, default=0, help='processes (0: every core)')
    parser.add_argument('--out', required=True, help='the best profile, JSON (ride --profile)')
    args = parser.parse_args(argv)
    if Path(args.out).exists():
        parser.error(f'--out {args.out}: exists already')
    winx = load_winx(Path(args.ride))
    fitness = (
        envelope_fitness(winx.geometry)
        if args.criterion == 'envelope'
        else source_fitness(winx.geometry)
    )
    with tqdm(total=args.generations, desc='differential evolution', unit='gen') as bar:

        def progress(_: object, best: float) -> None:
            bar.set_postfix(best=f'{best:.2f}')
            bar.update()

        optimum = optimize(
            fitness,
            winx.bounds,
            generations=args.generations,
            seed=args.seed,
            workers=args.workers or None,
            progress=progress,
        )
    profile = dict(zip(PROFILE_PARAMETERS, optimum.profile.vector.tolist(), strict=True))
    with Path(args.out).open('x', encoding='utf-8') as stream:
        json.dump({**profile, 'alpha_6': optimum.profile.alpha_6}, stream, indent=2)
    terms = optimum.fitness
    print(
        f'best: {json.dumps(profile)}\nfitness {terms.total:.3f}: fun '
        f'{terms.fun_seconds.tolist()} s, unsafe {terms.unsafe_seconds:.1f} s, jerk '
        f'{terms.jerk:.0f}; {optimum.evaluations} evaluations; written to {args.out}'
    )
    return 0


def music_build(argv: list[str]) -> int:
    """``kinestream music-build``: a MusIC database into the cache, on every core."""
    from kinestream.core.model.loading import (  # noqa: PLC0415
        CUSTOM,
        ModelSettings,
        muscle_physiology,
    )
    from kinestream.core.muscles.music.build import DEFAULT_DENSITY, build_database  # noqa: PLC0415
    from kinestream.core.muscles.recruitment.criteria import PolynomialCriterion  # noqa: PLC0415
    from kinestream.core.muscles.so_tool import load_static_optimization  # noqa: PLC0415
    from kinestream.launch.music import densities, progress_bar  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog='kinestream music-build', description=__doc__)
    parser.add_argument(
        '--model',
        required=True,
        help="OpenSim model (.osim), CusToM's own (BiomechanicalModel.mat), or custom",
    )
    parser.add_argument('--tables', default=None, help='CusToM tables folder (custom)')
    parser.add_argument('--height', type=float, default=0.0, help='m (custom)')
    parser.add_argument('--mass', type=float, default=0.0, help='kg (custom)')
    parser.add_argument('--calibration', default=None, help='calibration JSON (custom)')
    parser.add_argument('--actuators', default='', help='residual and reserve actuators (.xml)')
    parser.add_argument('--p', type=float, default=2.0)
    parser.add_argument('--density', type=densities, default=DEFAULT_DENSITY, help='k1,k2')
    parser.add_argument('--workers', type=int, default=0, help='processes (0: every core)')
    args = parser.parse_args(argv)
    custom = args.model == CUSTOM
    optimization = load_static_optimization(
        ModelSettings(
            args.model,
            tables=args.tables if custom else None,
            height=args.height,
            mass=args.mass,
            calibration=args.calibration,
        ),
        actuators=args.actuators,
        criterion=PolynomialCriterion(args.p),
        physiology=muscle_physiology(args.model),
    )
    with progress_bar() as progress:
        database = build_database(
            optimization, density=args.density, workers=args.workers or None, progress=progress
        )
    built = 'from the cache' if database.from_cache else f'built in {database.seconds:.1f} s'
    print(f'MusIC database {args.density}: {database.nodes} nodes, {built}')
    return 0


def info(argv: list[str]) -> int:
    """``kinestream info``: what a capture, a table or a bag holds."""
    from kinestream.core.reports.info import describe  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog='kinestream info', description=info.__doc__)
    parser.add_argument('files', nargs='+', help='.c3d, .trc, .mot, .sto files or bag directories')
    args = parser.parse_args(argv)
    for k, file in enumerate(args.files):
        print(('\n' if k else '') + describe(file))
    return 0


def export(argv: list[str]) -> int:
    """``kinestream export``: a recorded topic to an OpenSim .mot/.sto table or to CSV."""
    from kinestream.core.reports.export import export_topic  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog='kinestream export', description=export.__doc__)
    parser.add_argument('bag', type=Path, help='the recording')
    parser.add_argument('--topic', required=True, help='e.g. /kinematics/joint_states')
    parser.add_argument('--out', required=True, type=Path, help='.mot, .sto or .csv to create')
    args = parser.parse_args(argv)
    if args.out.exists():
        parser.error(f'--out {args.out}: exists already')
    rows = export_topic(args.bag, args.topic, args.out)
    print(f'{args.topic}: {rows} rows to {args.out}')
    return 0


TOOLS: dict[str, tuple[Callable[[list[str]], int], str]] = {
    'record': (record, 'record live topics into a new bag'),
    'ride-optimize': (ride_optimize, 'optimize the WINX profile (differential evolution)'),
    'music-build': (music_build, 'build a MusIC database into the cache'),
    'info': (info, 'summarise a capture, a table or a bag'),
    'export': (export, 'a recorded topic to .mot/.sto or CSV'),
}
ALIASES = {'ride-optimise': 'ride-optimize'}  # the command's former spelling


def main(argv: list[str] | None = None) -> int:
    """Run a subcommand; its exit code (1 on a bad file or parameter, 2 on a bad option)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv:
        argv[0] = ALIASES.get(argv[0], argv[0])
    commands = {**{k: v[1] for k, v in SCRIPTS.items()}, **{k: v[1] for k, v in TOOLS.items()}}
    commands['report'] = 'reports of a recording (PNG figures and an HTML page)'
    if not argv or argv[0] in {'-h', '--help'} or argv[0] not in commands:
        width = max(len(c) for c in commands)
        listing = '\n'.join(f'  {c:<{width}}  {text}' for c, text in commands.items())
        print(f'{__doc__}\nsubcommands:\n{listing}')
        return 0 if argv and argv[0] in {'-h', '--help'} else 2
    command, rest = argv[0], argv[1:]
    try:
        rest, entries = expand_parameters(rest)
        with errors_naming_files(entries, command):
            if command in SCRIPTS:
                return run_script(SCRIPTS[command][0], rest)
            if command == 'report':
                return run_script('report', rest)
            return TOOLS[command][0](rest)
    except KinestreamError as err:
        print(f'kinestream {command}: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
