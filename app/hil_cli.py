"""``rssbench hil run|emulate|replay``: the CAN hardware-in-the-loop commands.

Bus flags are python-can's own (``can.cli.add_bus_arguments``: ``-i/--interface``,
``-c/--channel``, ``-b/--bitrate``, ``--fd``, ``--data-bitrate``, ``--timing``, ``--bus-kwargs``);
without ``--interface`` python-can's configuration file applies. Progress and status lines go
to stderr; results to stdout. The flags are declared here as ``add_bus_arguments`` declares them
(a test pins them to it), so that building the command line imports neither python-can nor numpy
(issue 18); python-can is imported when a command opens a bus or parses ``--timing``/``--bus-kwargs``.

``hil run`` exits 1, with one warning line, when the run ended without a single sensor sample
(nothing, or no frame of the mapping's sensors, came on the bus; ``-o`` then holds no row).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path

from rssbench.describe_cli import add_description_args, describe_line, description_from_args
from rssbench.errors import InputError
from rssbench.filter.registry import DEFAULT_FILTER  # the same default as ``rssbench filter``


def _report(message: str) -> None:
    print(f"rssbench hil: {message}", file=sys.stderr, flush=True)


class _CanAction(argparse.Action):
    """A flag whose values python-can's own action ``can.cli.<can_action>`` parses, imported only
    when the flag is given (its errors and output are python-can's)."""

    can_action = ""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        import can.cli

        real = getattr(can.cli, self.can_action)(
            self.option_strings, self.dest, nargs=self.nargs, default=self.default,
            metavar=self.metavar, help=self.help,
        )  # fmt: skip
        real(parser, namespace, values, option_string)


class _BitTimingAction(_CanAction):
    can_action = "_BitTimingAction"


class _BusKwargsAction(_CanAction):
    can_action = "_BusKwargsAction"


def _bus_args(parser: argparse.ArgumentParser) -> None:
    """python-can's bus flags, as ``can.cli.add_bus_arguments(parser)`` (python-can 4.6) adds them,
    except that ``--interface`` has no choices: an unknown interface is our one-line error, not
    argparse's."""
    group = parser.add_argument_group("bus arguments")
    group.add_argument(
        "-c",
        "--channel",
        dest="channel",
        default=argparse.SUPPRESS,
        metavar="CHANNEL",
        help=r"Most backend interfaces require some sort of channel. For "
        r"example with the serial interface the channel might be a rfcomm"
        r' device: "/dev/rfcomm0". With the socketcan interface valid '
        r'channel examples include: "can0", "vcan0".',
    )
    group.add_argument(
        "-i",
        "--interface",
        dest="interface",
        default=argparse.SUPPRESS,
        help="""Specify the backend CAN interface to use. If left blank,
                        fall back to reading from configuration files.""",
    )
    group.add_argument(
        "-b",
        "--bitrate",
        dest="bitrate",
        type=int,
        default=argparse.SUPPRESS,
        metavar="BITRATE",
        help="Bitrate to use for the CAN bus.",
    )
    group.add_argument(
        "--fd", dest="fd", default=argparse.SUPPRESS, action="store_true", help="Activate CAN-FD support"
    )
    group.add_argument(
        "--data-bitrate",
        dest="data_bitrate",
        type=int,
        default=argparse.SUPPRESS,
        metavar="DATA_BITRATE",
        help="Bitrate to use for the data phase in case of CAN-FD.",
    )
    group.add_argument(
        "--timing",
        dest="timing",
        action=_BitTimingAction,
        nargs=argparse.ONE_OR_MORE,
        default=argparse.SUPPRESS,
        metavar="TIMING_ARG",
        help="Configure bit rate and bit timing. For example, use "
        "`--timing f_clock=8_000_000 tseg1=5 tseg2=2 sjw=2 brp=2 nof_samples=1` for classical CAN "
        "or `--timing f_clock=80_000_000 nom_tseg1=119 nom_tseg2=40 nom_sjw=40 nom_brp=1 "
        "data_tseg1=29 data_tseg2=10 data_sjw=10 data_brp=1` for CAN FD. "
        "Check the python-can documentation to verify whether your "
        "CAN interface supports the `timing` argument.",
    )
    group.add_argument(
        "--bus-kwargs",
        dest="bus_kwargs",
        action=_BusKwargsAction,
        nargs=argparse.ONE_OR_MORE,
        default=argparse.SUPPRESS,
        metavar="BUS_KWARG",
        help="Pass keyword arguments down to the instantiation of the bus class. "
        "For example, `-i vector -c 1 --bus-kwargs app_name=MyCanApp serial=1234` is equivalent "
        "to opening the bus with `can.Bus('vector', channel=1, app_name='MyCanApp', serial=1234)",
    )


def _bus_config(args: argparse.Namespace) -> dict:
    config: dict = {}
    for key in ("channel", "interface", "bitrate", "fd", "data_bitrate", "timing"):
        if key in args:
            config[key] = getattr(args, key)
    if "bus_kwargs" in args:
        config.update(args.bus_kwargs)
    return config


def _log_channel(config: dict):
    """The bus's channel for the traffic log: ``--channel``, else python-can's configuration's."""
    channel = config.get("channel")
    if channel is None:
        from can.util import load_config

        try:
            channel = load_config(config={k: v for k, v in config.items() if v is not None}).get("channel")
        except Exception:  # the bus is open already: its configuration loads; if not, the default
            channel = None
    return channel


def _codec(args: argparse.Namespace):
    """The codec of ``--dbc``/``--mapping``, with the tool's sensor axes (``--tool``, else the
    mapping's ``tool``: described once, for the filter and the frames alike)."""
    from rssbench.hil.dbc import Codec, load_mapping
    from rssbench.hil.setup import apply_tool
    from rssbench.sim.tool import ToolDescription

    codec = Codec(load_mapping(args.mapping, args.dbc))
    if getattr(args, "tool", None) is None and codec.mapping.tool is not None:
        args.tool = codec.mapping.tool  # the filter's description takes it too
    tool = getattr(args, "tool", None)
    if tool is not None:
        apply_tool(codec, ToolDescription.load(tool))
    return codec


def _finite(flag: str, value: float | None, positive: bool = False) -> None:
    if value is None:
        return
    if not math.isfinite(value) or (positive and not value > 0):
        raise InputError(f"{flag}: {value!r}, expected a finite number{' > 0' if positive else ''}")


def _filter(args: argparse.Namespace, codec):
    from rssbench.filter.registry import check_filter_name, make_filter
    from rssbench.hil.setup import filter_config, live_template

    check_filter_name(args.filter)  # before the scenario is built or a kernel imported
    _finite("--sample-rate", args.sample_rate, positive=True)
    described = description_from_args(args, None)  # --site, the field and gravity flags, --tool
    rate = args.sample_rate or codec.sample_rate_hz()
    template = live_template(rate, args.scenario, described)
    cfg = filter_config(template, ranges=codec.full_scale())  # a saturated reading: the filter flags it
    channels = tuple(c for c in ("mag", "gyro") if c in codec.roles)  # what the mapping's frames carry

    def say() -> None:  # once every input is checked: an error stays one line
        describe_line(f"hil {args.hil_command}", described, template.meta, args.filter, channels)

    return make_filter(args.filter, cfg), cfg, template.meta, say


def _default_log(kind: str) -> Path:
    return Path("out/hil") / f"{kind}-{time.strftime('%Y%m%d-%H%M%S')}.blf"


def _stop_on_sigterm(stop) -> None:
    """``kill PID`` calls ``stop`` (a ``threading.Event.set``) from a thread of its own. A signal
    handler runs in the main thread between two of its bytecodes, which may be inside that very
    Event's ``wait`` holding its condition's lock (not reentrant): ``set`` there waited on itself
    for ever (a runner caught so, all threads idle, in CI's udp_multicast test)."""
    import threading

    def handler(*_) -> None:
        threading.Thread(target=stop, name="sigterm", daemon=True).start()

    signal.signal(signal.SIGTERM, handler)


def _cmd_run(args: argparse.Namespace) -> int:
    from rssbench.hil.logs import TrafficLog, check_log_path
    from rssbench.hil.runner import Runner
    from rssbench.hil.sensorcheck import LiveSensorCheck
    from rssbench.hil.setup import open_bus

    _finite("--duration", args.duration, positive=True)
    log_path = check_log_path(args.log or _default_log("run"), reading=False)
    if args.out is not None:
        from rssbench.filter.interface.output import check_output_path

        check_output_path(args.out)
    codec = _codec(args)
    filt, cfg, meta, say = _filter(args, codec)  # the filter (a compiled one loads numba) after the checks
    config = _bus_config(args)
    bus = open_bus(config, "hil run")  # fail on a bad interface before anything else
    log = TrafficLog(log_path, channel=_log_channel(config))
    estimates = []
    check = LiveSensorCheck(meta, cfg.dt_s, _report)  # the units and signs of the first samples
    observers = [check] + ([lambda f, e, s: estimates.append(e)] if args.out is not None else [])
    try:
        view = _live_view(args, declination_rad=cfg.declination_rad)
    except BaseException:  # a bad viewer flag: one error line, the bus closed (not leaked)
        log.close()
        bus.shutdown()
        raise
    if view is not None:
        observers.append(view)  # never blocks: decimated, logged on its own thread
    runner = Runner(
        lambda: open_bus(config), codec, filt, cfg.dt_s, log=log, observers=observers, report=_report, bus=bus
    )
    say()  # every input checked: the site and tool used, what rss-ukf estimates (as `filter` says)
    _report(
        f"{filt.name} at {1.0 / cfg.dt_s:g} Hz on {config.get('interface', '(config)')} "
        f"{config.get('channel', '')}; logging to {log_path}"
    )
    _stop_on_sigterm(runner.stop)  # `kill PID` ends the run cleanly
    started = time.monotonic()
    try:
        status = runner.run(args.duration, status_every_s=args.status_every)
        check.finish()  # a run shorter than the check's window: checked on what came
    finally:
        log.close()
        if view is not None:
            view.close()  # with --serve: the viewer stays up until Ctrl-C
    _report(f"done: {status.summary()}")
    print(
        f"{status.samples} samples filtered, {status.tx_frames} frames sent; "
        f"log {log_path} ({log.count} frames)"
    )
    if args.out is not None:
        from rssbench.filter.interface.base import AttitudeStream
        from rssbench.filter.interface.output import write_attitude

        att = AttitudeStream.allocate(len(estimates), filt.output_meta())
        for i, e in enumerate(estimates):
            att.store(i, e)
        print(f"attitude -> {write_attitude(att, args.out)}")
    if not status.samples:  # a run with no result: said, and not a success
        bus_name = f"{config.get('interface', '(config)')} {config.get('channel', '')}".strip()
        ids = ", ".join(f"0x{i:X}" for i in sorted(codec.sensor_ids))
        took = f"in {time.monotonic() - started:.1f} s on {bus_name}"
        got = (
            f"{status.rx_frames} frames received {took}, no sensor sample among them"
            if status.rx_frames
            else f"no sensor frame received {took}"
        )
        print(
            f"rssbench: warning: hil run: {got}, expected the mapping's sensor frames (IDs {ids}); "
            "exit status 1",
            file=sys.stderr,
            flush=True,
        )
        return 1
    return 0


def _cmd_emulate(args: argparse.Namespace) -> int:
    from rssbench.hil.emulator import Emulator, play_log
    from rssbench.hil.logs import TrafficLog, check_log_path
    from rssbench.hil.setup import open_bus

    _finite("--speed", args.speed, positive=True)
    _finite("--duration", args.duration, positive=True)
    if (args.scenario is None) == (args.playback is None):
        raise InputError("hil emulate: expected SCENARIO or --playback LOG (one of them)")
    codec = _codec(args)
    if args.playback is not None:
        check_log_path(args.playback, reading=True)
        bus = open_bus(_bus_config(args), "hil emulate")
        try:
            _report(f"playing {args.playback} at {args.speed:g}x")
            n = play_log(args.playback, bus, codec, speed=args.speed, all_frames=args.all_frames)
        finally:
            bus.shutdown()
        print(f"{n} frames sent from {args.playback}")
        return 0
    from rssbench.sim.scenario import load_scenario, with_overrides

    scenario = with_overrides(load_scenario(args.scenario), seed=args.seed)
    log_path = check_log_path(args.log or _default_log("emulate"), reading=False)
    config = _bus_config(args)
    bus = open_bus(config, "hil emulate")
    log = TrafficLog(log_path, channel=_log_channel(config))
    view = None
    try:
        emu = Emulator(scenario, bus, codec, speed=args.speed, log=log)
        view = _live_view(args, model=emu.sim.model, root="tool")
        if view is not None:
            emu.on_chunk = lambda chunk: view.push_chunk(chunk, emu.status)
        _stop_on_sigterm(emu.stop)
        duration = args.duration if args.duration is not None else scenario.duration_s
        _report(
            f"emulating {scenario.name} for {duration:g} s at {args.speed:g}x real time, "
            f"{emu.sample_rate_hz:g} samples/s; logging to {log_path}"
        )
        status = emu.run(duration)
    finally:
        log.close()
        bus.shutdown()
        if view is not None:
            view.close()
    _report(f"done: {status.samples} samples, {status.tx_frames} frames sent, {status.commands} commands")
    print(f"{status.samples} samples sent; log {log_path} ({log.count} frames)")
    return 0


def _cmd_steer(args: argparse.Namespace) -> int:
    from rssbench.hil.setup import open_bus
    from rssbench.hil.steer import SteerController
    from rssbench.sim.control import AttitudeController

    for flag, value, positive in (
        ("--rop", args.rop, True), ("--speed", args.speed, True), ("--duration", args.duration, True),
        ("--dls-max", args.dls_max, True), ("--cycle", args.cycle, True),
        ("--sample-rate", args.sample_rate, True), ("--lookahead", args.lookahead, True),
        ("--integral", args.integral, True), ("--rate", args.rate, False),
        ("--start-md", args.start_md, False),
    ):  # fmt: skip
        _finite(flag, value, positive)
    if args.rate < 0 or args.start_md < 0:
        bad = ("--rate", args.rate) if args.rate < 0 else ("--start-md", args.start_md)
        raise InputError(f"{bad[0]}: {bad[1]!r}, expected a number >= 0")
    if args.mode == "build" and (args.target_inc is None or args.target_azi is None):
        raise InputError("hil steer --mode build: expected --target-inc DEG and --target-azi DEG")
    for flag, value, hi in (
        ("--target-inc", args.target_inc, 180.0),
        ("--target-azi", args.target_azi, 360.0),
    ):
        if value is not None and not (math.isfinite(value) and 0.0 <= value <= hi):
            raise InputError(f"{flag}: {value!r}, expected 0 to {hi:g} degrees")
    codec = _codec(args)
    if "attitude" not in codec.roles or "steer_cmd" not in codec.roles:
        raise InputError(
            f"{codec.mapping.source}: expected the attitude and steer_cmd roles mapped for hil steer"
        )
    controller = AttitudeController(
        args.mode, args.dls_max, args.cycle, args.target_inc, args.target_azi,
        lookahead_m=args.lookahead, integral_m=args.integral, rate_deg_per_30m=args.rate or 0.0,
    )  # fmt: skip
    rate = args.sample_rate or codec.sample_rate_hz()
    bus = open_bus(_bus_config(args), "hil steer")
    ctl = SteerController(bus, codec, controller, rate, args.rop, args.start_md, period_s=0.05 / args.speed)
    _stop_on_sigterm(ctl.stop)
    _report(
        f"steering ({args.mode}) on {args.interface or '(config)'} {args.channel or ''} at {rate:g} samples/s"
    )
    try:
        status = ctl.run(args.duration)
    finally:
        bus.shutdown()
    last = status.last
    where = f"; last command {last.target_tf_deg:.1f} deg at ratio {last.ratio:.2f}" if last else ""
    used = f"{status.used} of {status.attitude_frames} attitude frames steered on"
    print(f"{used}, {status.commands} commands sent{where}")
    return 0


def _live_view(args: argparse.Namespace, **kw):
    """The Rerun live view the viewer flags ask for, or None (then Rerun is not imported)."""
    from rssbench.viz.rerun_cli import wants_rerun

    if not wants_rerun(args):
        return None
    from rssbench.viz.rerun_live import LiveView

    return LiveView.from_args(args, **kw)


def _cmd_replay(args: argparse.Namespace) -> int:
    from rssbench.filter.interface.output import check_output_path, write_attitude
    from rssbench.hil.logs import check_log_path
    from rssbench.hil.replay import replay
    from rssbench.hil.sensorcheck import replay_check

    check_log_path(args.log_file, reading=True)
    if args.out is not None:
        check_output_path(args.out, inputs=[args.log_file])
    codec = _codec(args)
    filt, cfg, meta, say = _filter(args, codec)
    t0 = time.perf_counter()
    res = replay(args.log_file, codec, filt, cfg.dt_s)
    wall = time.perf_counter() - t0
    if res.skipped.count:
        _report(f"warning: {res.skipped.warning(args.log_file)}")
    if not len(res.attitude):
        ids = ", ".join(f"0x{i:X}" for i in sorted(codec.sensor_ids))
        why = "another tool's log needs its --mapping"
        if res.tx_sensor_frames and not res.rx_sensor_frames:  # the tool's frames, as sent: a sender's log
            why = (
                f"its {res.tx_sensor_frames} sensor frames are all sent ones, Tx: a sender's log such as "
                "`hil emulate --log` writes; replay the receiving `hil run --log`'s, or play this one to a "
                "runner with `hil emulate --playback`"
            )
        rx = res.status.rx_frames
        got = f"{rx} received frames, no sensor sample among them"
        if res.cut.found:  # the cut and the missing sensor frames in one line
            none = (
                f"none of the {rx} received frames before the cut is a sensor's"
                if not res.rx_sensor_frames
                else f"the {rx} received frames before the cut hold no sensor sample"
            )
            got = f"cut at {res.cut.at} ({res.cut.why}), and {none}"
        raise InputError(f"{args.log_file}: {got}, expected the mapping's sensor frames (IDs {ids}; {why})")
    if res.cut.found:
        print(f"rssbench: warning: {res.cut.warning(args.log_file)}", file=sys.stderr, flush=True)
    if args.check and not res.logged_attitude:
        raise InputError(
            f"{args.log_file}: no attitude frames to check against (none sent, Tx, in the log), "
            "expected the log of a `hil run` for --check"
        )
    say()
    replay_check(res.frames, meta, cfg.dt_s, _report)  # what the live run's sensor check said
    _report(f"replayed in {wall:.2f} s: {res.status.summary()}")
    print(
        f"{len(res.attitude)} samples through {filt.name} "
        f"({len(res.attitude) / max(wall, 1e-9):,.0f} samples/s)"
    )
    if res.logged_attitude:
        print(f"attitude frames identical to the live run's: {res.matched} of {res.logged_attitude}")
        for line in res.mismatches:
            print(f"  {line}")
    if args.out is not None:
        print(f"attitude -> {write_attitude(res.attitude, args.out)}")
    return 0 if res.matched == res.logged_attitude or not args.check else 1


def _filter_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "-f",
        "--filter",
        default=DEFAULT_FILTER,
        help=f"filter name, see rssbench filter --list (default: {DEFAULT_FILTER})",
    )
    p.add_argument(
        "--sample-rate", type=float, help="sensor sample rate, Hz (default: mapping, else DBC cycle time)"
    )
    p.add_argument(
        "--scenario",
        help="take site and sensor facts (field, gravity, delays) from this scenario "
        "(default: none: --site and --tool, else gravity and the field learnt from the data)",
    )
    add_description_args(p)


def _codec_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dbc", help="DBC file (default: the built-in models/can/rss_tool.dbc)")
    p.add_argument(
        "--mapping",
        help="TOML file mapping your DBC's message and signal names (default: the built-in mapping)",
    )


def add_hil_parser(sub) -> None:
    """Add ``hil`` with ``run``, ``emulate``, ``steer`` and ``replay`` to the ``rssbench`` subparsers."""
    from rssbench.viz.rerun_cli import add_rerun_args  # declares the flags; does not import rerun

    ph = sub.add_parser("hil", help="CAN hardware in the loop: live filtering, the simulated tool, replay")
    hs = ph.add_subparsers(dest="hil_command", required=True)

    pr = hs.add_parser("run", help="filter a tool's CAN frames live, send the attitude back, log everything")
    _bus_args(pr)
    _codec_args(pr)
    _filter_args(pr)
    pr.add_argument("--duration", type=float, help="stop after this many seconds (default: Ctrl-C)")
    pr.add_argument("--log", help="traffic log, .blf/.asc/.log (default: out/hil/run-<time>.blf)")
    pr.add_argument(
        "-o", "--out", help="also write the estimates (.csv or .parquet) at the end (default: none)"
    )
    pr.add_argument("--status-every", type=float, default=5.0, help="status line period, s (default: 5)")
    add_rerun_args(pr)
    pr.set_defaults(func=_cmd_run)

    pe = hs.add_parser("emulate", help="the MuJoCo simulator plays the tool on a bus (or --playback a log)")
    pe.add_argument("scenario", nargs="?", help="built-in scenario name or TOML file (or --playback)")
    _bus_args(pe)
    _codec_args(pe)
    pe.add_argument("--speed", type=float, default=1.0, help="times real time (default: 1)")
    pe.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    pe.add_argument("--seed", type=int, help="random seed of the simulation (default: the scenario's)")
    pe.add_argument("--log", help="traffic log (default: out/hil/emulate-<time>.blf)")
    pe.add_argument(
        "--playback", help="send this log's tool frames instead of simulating (default: none: simulate)"
    )
    pe.add_argument(
        "--all-frames", action="store_true", help="with --playback: every frame, not only the tool's"
    )
    add_rerun_args(pe)
    pe.set_defaults(func=_cmd_emulate)

    ps = hs.add_parser(
        "steer", help="the attitude controller on the bus: attitude frames in, steering commands out"
    )
    _bus_args(ps)
    _codec_args(ps)
    ps.add_argument(
        "--mode",
        choices=("hold", "build"),
        default="hold",
        help="hold the attitude, or build to a target (default: hold)",
    )
    ps.add_argument("--target-inc", type=float, help="build: target inclination, deg (required with build)")
    ps.add_argument(
        "--target-azi",
        type=float,
        help="build: target azimuth, deg, the filter's north (required with build)",
    )
    ps.add_argument(
        "--rop",
        type=float,
        required=True,
        help="rate of penetration, m/h: the depth the controller assumes (required)",
    )
    ps.add_argument(
        "--start-md",
        type=float,
        default=0.0,
        help="the sensor's measured depth at the start, m (default: 0; only recorded: the controller "
        "uses the metres drilled)",
    )
    ps.add_argument(
        "--dls-max", type=float, default=8.0, help="the tool's maximum dogleg, deg/30 m (default: 8)"
    )
    ps.add_argument(
        "--rate", type=float, default=0.0, help="planned dogleg, deg/30 m (default: the tool's maximum)"
    )
    ps.add_argument("--cycle", type=float, default=10.0, help="steering cycle, tool seconds (default: 10)")
    ps.add_argument(
        "--lookahead", type=float, default=3.0, help="metres an error is steered out over (default: 3)"
    )
    ps.add_argument(
        "--integral", type=float, default=12.0, help="integral time, metres drilled (default: 12)"
    )
    ps.add_argument("--sample-rate", type=float, help="the tool's samples/s (default: the mapping's)")
    ps.add_argument("--speed", type=float, default=1.0, help="the emulator's times real time (default: 1)")
    ps.add_argument("--duration", type=float, help="stop after this many wall seconds (default: Ctrl-C)")
    ps.set_defaults(func=_cmd_steer)

    pp = hs.add_parser("replay", help="a recorded log through the filter offline, as fast as possible")
    pp.add_argument("log_file", metavar="LOG", help="a .blf, .asc or candump .log file")
    _codec_args(pp)
    _filter_args(pp)
    pp.add_argument("-o", "--out", help="write the estimates (.csv or .parquet) (default: none)")
    pp.add_argument(
        "--check",
        action="store_true",
        help="exit 1 unless the attitude frames equal the live run's (a log without them: an error)",
    )
    pp.set_defaults(func=_cmd_replay)
