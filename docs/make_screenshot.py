"""Draw docs/tf_scan.png, the README's picture of the URDF and /tf over the scan:
`.venv/bin/python docs/make_screenshot.py`."""

from pathlib import Path

from walker_ros.deployment.policies import load_act
from walker_ros.robot.tf_drawing import screenshot

if __name__ == "__main__":
    print(screenshot(Path(__file__).with_name("tf_scan.png"), load_act("td3", "nominal")))
