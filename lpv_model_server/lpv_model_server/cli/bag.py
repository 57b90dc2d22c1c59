"""``lpv-bag``: play, record, describe and repair rosbag2 bags (MCAP) without rosbag2.

Bags are read and written with ``rosbags`` and travel through rclpy; they are genuine rosbag2 bags
that ``ros2 bag info`` / ``ros2 bag play`` of ROS 2 Jazzy accept.

Exit codes: 0 success (also when SIGINT / SIGTERM end a playback or a recording: the bag is closed
cleanly), 1 bad input (one ``ERROR: ...`` line on stderr, a traceback only with ``--debug``),
2 usage error.  ``play`` and ``record`` need the ROS environment (``source scripts/ros_env.sh``);
``info``, ``reindex`` and ``report`` do not; ``replay`` starts the node as well.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType
from typing import TYPE_CHECKING, Any

from .._version import __version__
from ..errors import LpvError
from .common import (
    EXIT_OK,
    EXIT_USAGE,
    Progress,
    common_options,
    count_at_least,
    non_negative_number,
    positive_number,
    run_tool,
)

if TYPE_CHECKING:
    from ..ros.bagio import BagInfo

__all__ = ["build_parser", "main"]

#: The line ``record`` prints (always, also with --quiet) once it is recording; callers wait for it.
READY_LINE = "recording {n} topics: {topics}"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``lpv-bag`` (all verbs)."""
    common = common_options()
    parser = argparse.ArgumentParser(
        prog="lpv-bag", description="rosbag2 bags (MCAP storage, metadata version 9) without rosbag2: played and "
        "recorded through rclpy, read and written with rosbags.")
    parser.add_argument("--version", action="version", version=f"lpv-bag {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")

    play = sub.add_parser("play", parents=[common], help="publish a bag's messages with their recorded timing",
                          description="Publish the messages of BAG with the recorded timing (scaled by 1/RATE) "
                          "and each topic's recorded QoS, as serialized messages. SIGINT or SIGTERM stop it.")
    play.add_argument("bag", metavar="BAG", help="bag directory")
    play.add_argument("--rate", type=positive_number, default=1.0, help="speed factor (default 1)")
    play.add_argument("--topics", nargs="+", metavar="T", help="play only these topics")
    play.add_argument("--loop", action="store_true", help="start again after the last message")
    play.add_argument("--start-offset", type=non_negative_number, default=0.0, metavar="S",
                      help="skip the first S seconds of the bag")
    play.add_argument("--wait-for-subscribers", type=count_at_least(0), default=0, metavar="N",
                      help="before playing, wait until each topic has N matched subscriptions")
    play.add_argument("--wait-timeout", type=positive_number, default=10.0, metavar="S",
                      help="give up waiting for subscribers after S seconds (default 10)")
    play.add_argument("--ack-timeout", type=non_negative_number, default=10.0, metavar="S",
                      help="at the end, wait up to S seconds for reliable messages to be acknowledged (default 10)")
    play.add_argument("--clock", type=positive_number, nargs="?", const=40.0, default=0.0, metavar="HZ",
                      help="publish the playback time on /clock at HZ (default 40) and with each message, as "
                      "ros2 bag play --clock does (for nodes with use_sim_time)")

    rec = sub.add_parser("record", parents=[common], help="record topics into a new bag",
                         description="Subscribe to TOPICs (types from the ROS graph, QoS compatible with the "
                         "publishers, whose offered QoS is recorded) and write an MCAP bag. Prints "
                         "'recording N topics: ...' once subscribed; SIGINT or SIGTERM close the bag. The bag "
                         "is flushed to disk every --flush-interval seconds; after a kill, 'lpv-bag reindex' "
                         "recovers what was flushed.")
    rec.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record")
    rec.add_argument("-o", "--output", required=True, metavar="BAG", help="bag directory to create")
    rec.add_argument("--all", action="store_true", dest="all_topics",
                     help="record every topic with a publisher (hidden ones excepted), also ones that appear later")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing bag at BAG")
    rec.add_argument("--discovery-timeout", type=positive_number, default=10.0, metavar="S",
                     help="wait up to S seconds for each TOPIC's publisher (default 10)")
    rec.add_argument("--max-messages", type=count_at_least(0), default=None, metavar="N", help="stop after N messages")
    rec.add_argument("--duration", type=positive_number, default=None, metavar="S", help="stop after S seconds")
    rec.add_argument("--flush-interval", type=positive_number, default=1.0, metavar="S",
                     help="write the bag to disk every S seconds (default 1)")

    info = sub.add_parser("info", parents=[common], help="describe a bag (like ros2 bag info)",
                          description="Topics, types, message counts, QoS, start, end and duration of BAG.")
    info.add_argument("bag", metavar="BAG", help="bag directory")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")

    rei = sub.add_parser("reindex", parents=[common], help="rebuild a bag whose recorder was killed",
                         description="Rewrite BAG's MCAP file (with its summary and index) and metadata.yaml from "
                         "the file's complete records; the incomplete end of a killed recording is dropped.")
    rei.add_argument("bag", metavar="BAG", help="bag directory")

    rep = sub.add_parser("replay", parents=[common], help="replay a bag through the model-server node, record it",
                         description="Start the model-server node on GRID, play the input topics of BAG into it "
                         "(every std_msgs/Float64 topic, one per axis: .../mach, .../altitude, ...; and an "
                         "lpv_msgs/SchedulingInput topic) and record the inputs and every output of the node into "
                         "the bag OUTPUT; stop once the node has reported every input. Needs the ROS environment.")
    rep.add_argument("grid", metavar="GRID", help="grid file written by lpv-grid build")
    rep.add_argument("bag", metavar="BAG", help="input bag")
    rep.add_argument("-o", "--output", required=True, metavar="OUTPUT", help="bag directory to create")
    rep.add_argument("--rate", type=positive_number, default=1.0, help="speed factor (default 1)")
    rep.add_argument("--input-topic", action="append", dest="input_topics", metavar="T",
                     help="play only this input topic of BAG (repeatable; default: every input topic)")
    rep.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                     help="a node parameter, as with --ros-args -p (repeatable)")
    rep.add_argument("--overwrite", action="store_true", help="replace an existing bag at OUTPUT")
    rep.add_argument("--timeout", type=positive_number, default=60.0, metavar="S",
                     help="seconds allowed for start-up and for the end of the replay (default 60)")

    frep = sub.add_parser("report", parents=[common], help="plots and a summary of a recorded flight",
                          description="Read a bag recorded from the node (lpv-bag replay or record) and write "
                          "figures of Mach, damping ratios, wing-tip responses and diagnostics over time, "
                          "flight_summary.json and index.html to the folder OUT.")
    frep.add_argument("bag", metavar="BAG", help="bag with the node's outputs")
    frep.add_argument("-o", "--output", required=True, metavar="OUT", help="report folder")
    return parser


def _missing(exc: ImportError) -> LpvError:
    return LpvError(f"cannot import {exc.name or 'a module lpv-bag needs'} ({exc}): lpv-bag needs rosbags, and "
                    "rclpy for play and record (`source scripts/ros_env.sh`, or a sourced ROS 2 Jazzy)")


class _Signals:
    """Inside the ``with`` block SIGINT and SIGTERM set ``stop`` (a second one: KeyboardInterrupt).

    Entered by ``play`` and ``record`` before they import rclpy (which then installs no handlers
    of its own); the previous handlers come back on exit.
    """

    _SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.stop = threading.Event()
        self._previous: list[Any] = []

    def __enter__(self) -> _Signals:
        self._previous = [signal.signal(sig, self._handler) for sig in self._SIGNALS]
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, previous in zip(self._SIGNALS, self._previous, strict=True):
            signal.signal(sig, previous)

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.stop.is_set():
            raise KeyboardInterrupt
        self.stop.set()


def _play(args: argparse.Namespace) -> int:
    prog = Progress(quiet=args.quiet)
    with _Signals() as signals:
        try:
            from ..ros.bag_tools import play
        except ImportError as exc:
            raise _missing(exc) from None
        try:
            result = play(args.bag, rate=args.rate, topics=args.topics, loop=args.loop,
                          start_offset=args.start_offset, wait_for_subscribers=args.wait_for_subscribers,
                          wait_timeout=args.wait_timeout, ack_timeout=args.ack_timeout, stop=signals.stop,
                          clock_hz=args.clock,
                          progress=lambda done, total: prog(f"playing {args.bag}", done, total), note=prog.note)
        finally:
            prog.close()
    prog.note(f"{'stopped after' if result.stopped else 'played'} {result.published} messages from {args.bag}")
    return EXIT_OK


def _record(args: argparse.Namespace) -> int:
    if not args.topics and not args.all_topics:
        print("ERROR: give at least one TOPIC to record, or --all", file=sys.stderr)
        return EXIT_USAGE
    prog = Progress(quiet=args.quiet)

    def ready(topics: list[str]) -> None:
        print(READY_LINE.format(n=len(topics), topics=", ".join(topics) or "none yet"), file=sys.stderr, flush=True)

    with _Signals() as signals:
        try:
            from ..ros.bag_tools import record
        except ImportError as exc:
            raise _missing(exc) from None
        result = record(args.output, args.topics, all_topics=args.all_topics, overwrite=args.overwrite,
                        discovery_timeout=args.discovery_timeout, max_messages=args.max_messages,
                        duration=args.duration, flush_interval=args.flush_interval, stop=signals.stop, ready=ready,
                        progress=lambda n: prog.note(f"recorded {n} messages"), note=prog.note)
    counts = ", ".join(f"{topic}: {n}" for topic, n in result.topics.items())
    prog.note(f"wrote {result.path}: {result.messages} messages ({counts})")
    return EXIT_OK


def _info_dict(info: BagInfo) -> dict[str, Any]:
    return {
        "path": str(info.path), "version": info.version, "storage": info.storage, "ros_distro": info.ros_distro,
        "files": list(info.files), "size_bytes": info.size_bytes, "message_count": info.message_count,
        "start_ns": info.start_ns, "end_ns": info.end_ns, "duration_ns": info.duration_ns,
        "topics": [{"name": t.name, "type": t.msgtype, "count": t.count, "type_description_hash": t.type_hash,
                    "offered_qos_profiles": [vars(q) for q in t.qos_profiles], "playback_qos": vars(t.qos)}
                   for t in info.topics],
    }


def _info(args: argparse.Namespace) -> int:
    try:
        from ..ros.bagio import bag_info, info_lines
    except ImportError as exc:
        raise _missing(exc) from None

    info = bag_info(args.bag)
    if args.json:
        print(json.dumps(_info_dict(info), indent=2))
    else:
        print("\n".join(info_lines(info)))
    return EXIT_OK


def _reindex(args: argparse.Namespace) -> int:
    try:
        from ..ros.bagio import reindex
    except ImportError as exc:
        raise _missing(exc) from None

    res = reindex(args.bag)
    state = "it was closed" if res.complete else f"dropped an incomplete tail of {res.dropped_bytes} bytes"
    counts = ", ".join(f"{topic}: {n}" for topic, n in res.topics.items()) or "no topics"
    Progress(quiet=args.quiet).note(f"reindexed {res.path}: {res.messages} messages ({counts}); {state}")
    return EXIT_OK


def _params(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            raise LpvError(f"node parameter {item!r}: expected NAME:=VALUE")
        out[name] = value
    return out


def _replay(args: argparse.Namespace) -> int:
    params = _params(args.param)
    prog = Progress(quiet=args.quiet)
    try:
        from ..ros.replay import replay
    except ImportError as exc:
        raise _missing(exc) from None
    res = replay(args.grid, args.bag, args.output, rate=args.rate, node_params=params,
                 input_topics=args.input_topics,
                 overwrite=args.overwrite, timeout=args.timeout, note=prog.note)
    counts = ", ".join(f"{topic}: {n}" for topic, n in res.recorded.items())
    prog.note(f"wrote {res.output}: {sum(res.recorded.values())} messages ({counts}) in {res.wall_time:.1f} s")
    return EXIT_OK


def _report(args: argparse.Namespace) -> int:
    try:
        from ..report.flight import write_flight_report
    except ImportError as exc:
        raise _missing(exc) from None
    files = write_flight_report(args.bag, args.output)
    Progress(quiet=args.quiet).note(f"wrote {len(files)} files to {args.output} (open {files[-1]})")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``lpv-bag``."""
    handlers = {"play": _play, "record": _record, "info": _info, "reindex": _reindex, "replay": _replay,
                "report": _report}
    return run_tool(build_parser(), argv, handlers)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
