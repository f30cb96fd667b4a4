"""Builds harris_core for Icarus and runs test_harris_core.py (cocotb's Python runner)."""
import glob
import os
import sys
import xml.etree.ElementTree as ET

from cocotb_tools.runner import get_runner

rtl, work = os.environ["RTL"], os.environ["WORK"]
here = os.path.dirname(os.path.abspath(__file__))
runner = get_runner("icarus")
runner.build(sources=sorted(glob.glob(os.path.join(rtl, "*.v"))), hdl_toplevel="harris_core",
             includes=[rtl], build_dir=os.path.join(work, "build"), always=True,
             build_args=["-g2005"], timescale=("1ns", "1ps"))
results = runner.test(hdl_toplevel="harris_core", test_module="test_harris_core",
                      test_dir=here, build_dir=os.path.join(work, "build"),
                      results_xml=os.path.join(work, "results.xml"))
tests = ET.parse(results).getroot().iter("testcase")
failed = passed = 0
for t in tests:
    if t.find("failure") is not None or t.find("error") is not None:
        failed += 1
    else:
        passed += 1
print(f"cocotb: {passed} passed, {failed} failed")
sys.exit(1 if failed or not passed else 0)
