"""A normal (non-editable) install must contain every subpackage, and no top-level `wrappers`."""

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_wheel_contains_all_subpackages(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    (wheel,) = tmp_path.glob("swarm_env-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    pkgs = {n.rsplit("/", 1)[0] for n in names if n.endswith("__init__.py")}
    assert {"swarm_env", "swarm_env/cbf", "swarm_env/cli", "swarm_env/evaluation", "swarm_env/wrappers"} <= pkgs
    found = {p for p in (ROOT / "swarm_env").rglob("__init__.py")}
    for init in found:
        rel = init.parent.relative_to(ROOT).as_posix()
        assert rel in pkgs, f"{rel} is not in the wheel"
    assert not any(n.startswith("wrappers/") for n in names)
    assert "swarm_env/py.typed" in names
    (entry_points,) = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
    assert "swarm-env = swarm_env.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()
