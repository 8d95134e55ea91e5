"""`imuarm demo`: the whole system against the simulator (run.py: the job and its link part; cell.py: calibration
and teleoperation on the virtual C3; teleop.py: the scripted square and lift; operator.py: the scripted hand;
tape.py: the host alone, re-run on a live session's inputs).

The demo is the one part of the product, besides `imuarm.sim` itself, that may import the simulator.
"""

from imuarm.demo.run import run_demo

__all__ = ["run_demo"]
