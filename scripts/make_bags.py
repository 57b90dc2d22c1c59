"""Write the air-data bags of bags/ from the seeded profiles of lpv_model_server.flight_profiles.

    .venv/bin/python scripts/make_bags.py [--out bags] [--only NAME ...]

Each profile becomes a rosbag2 bag (MCAP storage, metadata version 9) with one topic per axis,
``mach`` (and ``altitude`` for the Mach x altitude profiles), std_msgs/msg/Float64, offered QoS
reliable / volatile / keep-last 10, whose log timestamps are the profile's times from
2026-06-01T12:00:00Z (nanoseconds); on two axes each time's Mach message is written before its
altitude message. The profiles, their noise model and the fault lists of ``faulty_air_data`` and
``faulty_envelope`` (each fault with its time and axis) are documented in
``lpv_model_server/lpv_model_server/flight_profiles.py``; the same seeds give the same bags, byte
for byte in their messages, on any machine.

``--node-output GRID`` also writes ``node_accel_climb``: ``accel_climb`` replayed in real time
through the model-server node on ``GRID`` (the default grid of scripts/demo.sh), with the node's
outputs (``/lpv/model``, ``/lpv/wing_tip_response``, ``/diagnostics``, ``/lpv/grid_info``) and the
input recorded, for Foxglove or PlotJuggler.  ``--envelope-node-output GRID`` likewise writes
``node_envelope_climb`` from ``envelope_climb`` on a grid of the gtm-like-envelope preset
(:data:`ENVELOPE_GRID` says how it is built).  Both need the ROS environment
(``source scripts/ros_env.sh``).  To keep the committed bags small, the node runs with a deadband of
0.005 Mach and publishes a response once a second (:data:`NODE_BAG_PARAMS`).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from lpv_model_server.flight_profiles import ENVELOPE_PROFILES, PROFILES, flight_profile
from lpv_model_server.ros.bagio import BagWriter, TopicQos
from lpv_model_server.ros.typestore import lpv_typestore

ROOT = Path(__file__).resolve().parents[1]
#: Node parameters of the committed node-output bag.
NODE_BAG_PARAMS = {"deadband": 0.005, "response_rate_hz": 1.0, "response_horizon": 2.0, "response_dt": 0.01,
                   "excitation": "gust", "qos_depth": 1000}
#: How the grid of ``node_envelope_climb`` is built: the settings of scripts/demo.sh on the
#: gtm-like-envelope preset (every face of its alignment consistent: real modes matched by order).
ENVELOPE_GRID = ("lpv-grid generate --preset gtm-like-envelope -o envelope.npz && lpv-grid build envelope.npz "
                 "--norm h2 --delta 20 --criterion optimal --modes 6 -o grid2d.npz")


@contextmanager
def staged(out: Path, name: str) -> Iterator[Path]:
    """A path to write the bag ``out/name`` at, moved to its final name only when the block succeeds.

    The bag is written under a temporary parent and renamed, so a bag under the final name is
    always complete; the MCAP file inside keeps the bag's own name.
    """
    staging = out / f".{name}.staging"
    if staging.exists():
        shutil.rmtree(staging)
    yield staging / name
    path = out / name
    if path.exists():
        shutil.rmtree(path)
    (staging / name).rename(path)
    staging.rmdir()


def write_profile_bag(name: str, out: Path) -> Path:
    """Write the bag of profile ``name`` to ``out/name`` (replacing it) and return its path."""
    prof = flight_profile(name)
    Float64 = lpv_typestore().types["std_msgs/msg/Float64"]
    with staged(out, name) as tmp, BagWriter(tmp) as bag:
        for axis in prof.axes:
            bag.add_topic(axis, "std_msgs/msg/Float64", TopicQos(reliability="reliable", durability="volatile",
                                                                   history="keep_last", depth=10))
        for stamp, axis, value in zip(prof.timestamps_ns().tolist(), prof.axis_index.tolist(), prof.values.tolist(),
                                      strict=True):
            bag.write(prof.axes[axis], int(stamp), Float64(data=float(value)))
    return out / name


def write_node_bag(grid: Path, out: Path, flight: str) -> Path:
    """Replay ``out/<flight>`` (every input topic) through the node on ``grid`` into ``out/node_<flight>``."""
    from lpv_model_server.ros.replay import replay

    name = f"node_{flight}"
    with staged(out, name) as tmp:
        res = replay(grid, out / flight, tmp, rate=1.0, node_params=NODE_BAG_PARAMS,
                     note=lambda text: print(text, file=sys.stderr))
    path = out / name
    print(f"{path}: {sum(res.recorded.values())} messages ({res.recorded})", file=sys.stderr)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "bags", help="folder of the bags (default: bags/)")
    ap.add_argument("--only", nargs="+", choices=PROFILES + ENVELOPE_PROFILES, help="write only these profiles")
    ap.add_argument("--node-output", type=Path, metavar="GRID",
                    help="also record node_accel_climb from the node on this grid file (the grid of demo.sh)")
    ap.add_argument("--envelope-node-output", type=Path, metavar="GRID",
                    help="also record node_envelope_climb from the node on this Mach x altitude grid file "
                    f"(built as: {ENVELOPE_GRID})")
    ap.add_argument("--node-only", action="store_true", help="with --(envelope-)node-output: skip the input bags")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in [] if args.node_only else (args.only or PROFILES + ENVELOPE_PROFILES):
        path = write_profile_bag(name, args.out)
        prof = flight_profile(name)
        print(f"{path}: {prof.times.size} messages ({', '.join(prof.axes)}), {prof.duration:.2f} s at "
              f"{prof.rate_hz:g} Hz", file=sys.stderr)
    if args.node_output is not None:
        write_node_bag(args.node_output, args.out, "accel_climb")
    if args.envelope_node_output is not None:
        write_node_bag(args.envelope_node_output, args.out, "envelope_climb")
    return 0


if __name__ == "__main__":
    sys.exit(main())
