"""Meshcat: a saved replay is self-contained and, opened in headless Chromium, shows the scene."""

import os
import shutil
import subprocess

import pytest

from conftest import CLI
from matplotlib.image import imread



@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    folder = tmp_path_factory.mktemp("replay")
    out = subprocess.run([*CLI, "simulate", "--object", "orange", "--duration", "1", "--hold", "0.2",
                          "--json", "--html", "replay.html"], cwd=folder, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("{")  # the JSON alone on stdout
    assert out.stderr == "replay saved to replay.html\n"  # and not Meshcat's "listening" INFO line
    return folder / "replay.html"


def test_replay_is_self_contained(replay):
    html = replay.read_text()
    assert len(html) > 100_000 and "<script" in html
    assert 'src="http' not in html and "src='http" not in html  # nothing fetched from the network


def chromium():
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (.ci/run installs Debian's chromium)")
        pytest.skip("chromium is not installed")
    return path


def test_replay_renders_the_scene_in_chromium(replay, tmp_path):
    shot = tmp_path / "shot.png"
    subprocess.run([chromium(), "--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                    "--use-angle=swiftshader", "--window-size=900,700", "--virtual-time-budget=8000",
                    # A profile of its own: another chromium, or a stale lock in the shared one, cannot hold it up.
                    f"--user-data-dir={tmp_path / 'profile'}", "--no-first-run",
                    f"--screenshot={shot}", replay.as_uri()], capture_output=True, timeout=120, check=True)
    image = imread(shot)[..., :3]
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    orange = (r > g + 0.15) & (g > b + 0.15)  # the grasped object
    dark = image.max(axis=-1) < 0.2            # the finger's black links
    assert orange.mean() > 0.005, f"no object in the screenshot ({orange.mean():.4f} orange)"
    assert dark.mean() > 0.002, f"no finger in the screenshot ({dark.mean():.4f} dark)"
    assert image.std() > 0.05  # not a blank page
