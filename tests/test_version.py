"""The version comes from one place: the repository's VERSION file. Each ROS package's package.xml must
spell it (ROS reads it there); the installed packages report it."""

import re
from importlib.metadata import version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_has_the_repositorys_version() -> None:
    wanted = (ROOT / "VERSION").read_text().strip()
    assert re.fullmatch(r"\d+\.\d+\.\d+", wanted)
    manifests = sorted((ROOT / "src").glob("*/package.xml"))
    assert len(manifests) >= 7
    for manifest in manifests:
        found = re.search(r"<version>([^<]+)</version>", manifest.read_text()).group(1)
        assert found == wanted, f"{manifest}: version {found}, VERSION says {wanted}"
    import deder_msgs_py
    import deder_training

    assert deder_training.__version__ == version("deder_training") == wanted
    assert deder_msgs_py.__version__ == wanted
