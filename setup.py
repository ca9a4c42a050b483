"""Quattro ROS: transformer-accelerated iLQR as ROS 2 control nodes.

Installs with plain pip (no ROS needed) and with colcon as an ament_python
package. The ROS data files (marker, package.xml, launch/, config/, models/)
go under share/quattro_ros; setup.cfg puts the executables under
lib/quattro_ros so that ``ros2 run quattro_ros mpc_node`` finds them.
"""
from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = "quattro_ros"


def share(subdir, pattern="*"):
    files = [f for f in glob(os.path.join(subdir, "**", pattern), recursive=True) if os.path.isfile(f)]
    by_dir = {}
    for f in files:
        by_dir.setdefault(os.path.join("share", PACKAGE, os.path.dirname(f)), []).append(f)
    return sorted(by_dir.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    description="Transformer-accelerated iLQR (iLQR-TF) MPC nodes for ROS 2, with MuJoCo simulation",
    long_description=open("README.md", encoding="utf-8").read() if os.path.exists("README.md") else "",
    long_description_content_type="text/markdown",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(include=["quattro_ros", "quattro_ros.*", "quattro_msgs_py", "quattro_msgs_py.*",
                                    "sim_bridge", "sim_bridge.*"]),
    package_data={"sim_bridge": ["assets/*.xml", "mj_rollout.c"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
        *share("launch"),
        *share("config"),
        *share("models"),
        *share("hls"),
        *share("robots"),
    ],
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "numba>=0.58",
        "mujoco>=3.1",
        "cyclonedds>=0.10.5",
        "pyyaml>=6",
        "tqdm>=4.60",
        "matplotlib>=3.7",
        "safetensors>=0.4",
        "torch>=2.2,<3",
    ],
    extras_require={
        "onnx": ["onnx>=1.15", "onnxruntime>=1.17", "onnxscript>=0.1"],
        "hls": ["hls4ml>=1.0"],
        # quattro sim --video run.mp4 (GIF needs only Pillow, which matplotlib brings)
        "video": ["imageio>=2.9", "imageio-ffmpeg>=0.4"],
        # Crocoddyl 3.2.1's wheel pairs with pin 4.1, whose binaries disagree with it; 3.1.0 needs pin 3.8.0's.
        "peers": ["cvxpy>=1.5", "osqp>=1.0", "ecos>=2.0", "scs>=3.2", "clarabel>=0.9", "casadi>=3.6",
                  "crocoddyl==3.1.0", "pin==3.8.0", "cmeel-urdfdom<5", "cmeel-tinyxml2<11"],
        # quattro collect / sweep --executor ray; [default] brings the Ray Client (ray:// addresses) and `ray start`.
        "ray": ["ray[default]>=2.60"],
        # The showcase robots' MJCFs (robots/*.yaml): Gymnasium ships them (MIT license).
        "robots": ["gymnasium>=1.4,<2"],
        "test": ["pytest>=7", "onnx>=1.15", "onnxruntime>=1.17", "onnxscript>=0.1", "hls4ml>=1.0",
                 "gymnasium>=1.4,<2"],
    },
    entry_points={
        "console_scripts": [
            "sim_node = quattro_ros.nodes.sim_node:main",
            "mpc_node = quattro_ros.nodes.mpc_node:main",
            "blender_node = quattro_ros.nodes.blender_node:main",
            "quattro = quattro_ros.cli:main",
        ],
    },
    zip_safe=False,
)
