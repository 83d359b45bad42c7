"""One process for a small backseat computer: estimator_node and postdive_node in one
SingleThreadedExecutor (one DDS participant's worth of threads instead of two
processes). The nodes, topics and parameters are exactly those of the two-process
graph: ``ros2 run glider_adcp_nav onboard_node --ros-args --params-file
estimator.yaml --params-file postdive.yaml`` (``-p estimator:name:=value`` reaches one
node only). The post-dive solves still run in their worker thread, so the estimator
keeps taking inputs while a dive is solved.
"""

from __future__ import annotations

from .estimator_node import EstimatorNode
from .postdive_node import PostDiveNode
from .runtime import spin_node


def main(args=None) -> int:
    return spin_node((EstimatorNode, PostDiveNode), args)


if __name__ == "__main__":
    raise SystemExit(main())
