"""Demo step: start the model-server node on a grid file, ask it for models, print what it answered.

Run with the venv's python and the ROS environment (scripts/demo.sh does both).  Waits on DDS events
with a deadline; stops the node with SIGINT at the end and checks that it exited cleanly.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from lpv_msgs.msg import StateSpaceModel
from lpv_msgs.srv import GetModel

TIMEOUT = 30.0


def main(grid_file: str) -> int:
    node_proc = subprocess.Popen([sys.executable, "-m", "lpv_model_server.ros.node", "--ros-args",
                                  "-p", f"grid_file:={grid_file}"], env=dict(os.environ))
    rclpy.init()
    node = rclpy.create_node("lpv_demo_client")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    got: list[StateSpaceModel] = []
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Float64, "mach", qos)
    node.create_subscription(StateSpaceModel, "lpv/model", got.append, qos)
    cli = node.create_client(GetModel, "lpv/get_model")
    deadline = time.monotonic() + TIMEOUT
    try:
        while pub.get_subscription_count() == 0 or node.count_publishers("lpv/model") == 0:
            if time.monotonic() > deadline:
                raise RuntimeError("the node did not come up")
            ex.spin_once(timeout_sec=0.05)
        if not cli.wait_for_service(timeout_sec=TIMEOUT):
            raise RuntimeError("the node's service did not come up")
        fut = cli.call_async(GetModel.Request(mach=0.7))
        while not fut.done():
            ex.spin_once(timeout_sec=0.05)
        res = fut.result()
        print(f"[demo] GetModel(0.7): success={res.success} n_states={res.model.n_states} "
              f"grid={res.model.grid_id[:12]}")
        for mach in (0.6, 0.78, 0.86):
            n = len(got)
            pub.publish(Float64(data=mach))
            while len(got) == n:
                if time.monotonic() > deadline:
                    raise RuntimeError("no model published")
                ex.spin_once(timeout_sec=0.05)
            m = got[-1]
            unstable = [md.name for md in m.modes if md.unstable]
            print(f"[demo] Mach {m.mach:.2f}: status {m.status}, {m.n_states} states, "
                  f"least damping {min(md.damping_ratio for md in m.modes):+.4f}, unstable: {unstable or 'none'}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        node_proc.send_signal(signal.SIGINT)
        code = node_proc.wait(timeout=TIMEOUT)
    print(f"[demo] node stopped cleanly (exit code {code})")
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
