"""Where the package's data lives, in a source tree, a pip install or a ROS install."""
from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

PACKAGE = "quattro_ros"


def _candidates(subdir: str):
    # Source tree or editable install: the folder sits beside the package.
    yield Path(__file__).resolve().parent.parent / subdir
    # pip install: data_files land under <prefix>/share/quattro_ros.
    yield Path(sys.prefix) / "share" / PACKAGE / subdir
    # colcon install: every prefix on AMENT_PREFIX_PATH.
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            yield Path(prefix) / "share" / PACKAGE / subdir


def data_dir(subdir: str) -> Path:
    """The first existing ``subdir`` (``models``, ``config``, ``launch``) of this package."""
    for path in _candidates(subdir):
        if path.is_dir():
            return path
    tried = ", ".join(str(p) for p in _candidates(subdir))
    raise FileNotFoundError(f"cannot find the package's '{subdir}' folder; looked in: {tried}")


def shown_path(path) -> str:
    """A path as a message shows it: relative to the working directory when inside it, else as it is."""
    try:
        rel = os.path.relpath(path)
    except ValueError:      # another drive
        return str(path)
    return str(path) if rel.startswith("..") else rel


def models_dir() -> Path:
    return data_dir("models")


def mjcf_path(name: str) -> Path:
    """Path of a shipped MJCF model (``cartpole`` or ``quadrotor``).

    Located through the import system without importing ``sim_bridge``, so that
    the control core can read model parameters without loading MuJoCo.
    """
    spec = importlib.util.find_spec("sim_bridge")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("the sim_bridge package (which holds the MJCF assets) is not installed")
    path = Path(list(spec.submodule_search_locations)[0]) / "assets" / f"{name}.xml"
    if not path.is_file():
        raise FileNotFoundError(f"no MJCF model '{name}' at {path}")
    return path
